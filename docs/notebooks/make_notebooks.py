"""Write the notebooks of the docs (unexecuted; ``make docs`` and the tests execute them):
``python docs/notebooks/make_notebooks.py``. The source of truth is this file."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

SEED000 = [
    new_markdown_cell(
        "# The seed 000 redesign\n\n"
        "Seed 000 (Bowling & Khatib, ICRA 2000, §4) halves the peak torque of the PUMA 560's third "
        "actuator (1.62 → 0.81 N·m) and reports the actuation efficiency α of a configuration going "
        "from 38 % to 78 %. Here: map the PUMA 560 with both actuator sets (`configs/puma560.toml`: "
        "seed 001 Table 1, 480 configurations), find that configuration, draw its DCC and overlay the "
        "two sets' statistical hypersurfaces. The same as `make map ROBOT=puma560` followed by "
        "`python -m pipeline compare puma560 --sets original,redesign_j3_half`."
    ),
    new_code_cell(
        "import tempfile\n"
        "from pathlib import Path\n\n"
        "import polars as pl\n"
        "import pipeline as dc\n\n"
        "out = Path(tempfile.mkdtemp()) / 'puma560'\n"
        "run = dc.run_map('puma560', out, scheduler='sync').open()\n"
        "stats = dc.hypersurface(run, scheduler='sync')      # stats/: one row per set x ray\n"
        "run.capability.group_by('actuator_set').agg(pl.len(), pl.col('alpha_pct').median()).sort('actuator_set').collect()"
    ),
    new_markdown_cell(
        "The configuration closest to the seed's pair (38 % → 78 %): α of the original motors against α "
        "with actuator 3 halved, per configuration (`compare`'s frame)."
    ),
    new_code_cell(
        "cmp = dc.compare(out, sets=('original', 'redesign_j3_half'))\n"
        "frame = cmp.frame.select('config_id', 'alpha_pct_a', 'alpha_pct_b', 'alpha_pct_ratio', "
        "'limiting_lin_a', 'limiting_lin_b')\n"
        "gap = (pl.col('alpha_pct_a') - 38).abs() + (pl.col('alpha_pct_b') - 78).abs()   # percentage points\n"
        "best = frame.with_columns(gap.round(6).alias('gap')).sort('gap', 'config_id')  # ties: lowest id\n"
        "k = int(best['config_id'][0])\n"
        "best.head(4)"
    ),
    new_code_cell(
        "s = cmp.summary['quantities']['alpha_pct']\n"
        "row = frame.filter(pl.col('config_id') == k).row(0, named=True)\n"
        "print(f\"config {k}: alpha {row['alpha_pct_a']:.1f} % -> {row['alpha_pct_b']:.1f} %\")\n"
        "print(f\"median alpha ratio over {s['ratio']['n']} configurations: {s['ratio']['median']:.3f}\")\n"
        "print(f\"improved in {100 * s['improved']['share']:.0f} % of the configurations\")"
    ),
    new_markdown_cell(
        "The DCC at rest of that configuration, both sets (the `dcc` dataset: one row per segment, "
        "labelled with its limiting actuator)."
    ),
    new_code_cell(
        "import matplotlib.pyplot as plt\n"
        "from IPython.display import Image\n"
        "from pipeline.viz.compare import png_bytes   # a figure as PNG bytes, shown inline\n\n"
        "seg = run.dcc.filter((pl.col('config_id') == k) & (pl.col('level') == 'rest')).sort('actuator_set', 'segment').collect()\n"
        "fig, ax = plt.subplots(figsize=(6, 4))\n"
        "for (name,), g in seg.group_by(['actuator_set'], maintain_order=True):\n"
        "    ls = '-' if name == 'original' else '--'\n"
        "    for r in g.iter_rows(named=True):\n"
        "        ax.plot([r['acc_lin_0'], r['acc_lin_1']], [r['acc_ang_0'], r['acc_ang_1']], ls, color=f\"C{r['actuator'] - 1}\")\n"
        "        ax.annotate(f\"{r['actuator']}\", ((r['acc_lin_0'] + r['acc_lin_1']) / 2, (r['acc_ang_0'] + r['acc_ang_1']) / 2))\n"
        "ax.set_xlabel('|v\\'| [m/s²]'); ax.set_ylabel('|ω\\'| [rad/s²]')\n"
        "ax.set_title(f'DCC at rest, config {k} (solid: original, dashed: redesign_j3_half)')\n"
        "ax.set_xlim(left=0); ax.set_ylim(bottom=0)\n"
        "Image(png_bytes(fig))"
    ),
    new_markdown_cell(
        "The statistical hypersurfaces of both sets on the same axes (what `compare` writes into `compare/`)."
    ),
    new_code_cell(
        "from pipeline.viz.compare import compare_figures\n\n"
        "figures, note = compare_figures(cmp)\n"
        "Image(png_bytes(dict(figures)['hypersurface_original--redesign_j3_half_acc_lin_acc_ang']))"
    ),
    new_markdown_cell(
        "**The recording.** `python -m pipeline record puma560 --out DIR` writes `DIR/puma560.rrd` "
        "(rerun-sdk 0.41); open it with `python -m pipeline show puma560 --out DIR` or `rerun DIR/puma560.rrd`. "
        "The docs are built offline without `rerun-notebook`, so here is a still of the arm instead "
        "(`python -m pipeline plot puma560 --config-id 104`):\n\n"
        "![PUMA 560, configuration 104](../arm_puma560_config104.png)"
    ),
]

PANDA = [
    new_markdown_cell(
        "# Panda payload map\n\n"
        "A 7-joint arm (Franka Emika Panda, `configs/panda.toml`: flange frame, Franka's published "
        "joint torques) and its payload capacity over the workspace: per configuration the heaviest "
        "point mass at the flange with which it still lifts at 2 m/s² in every direction (point "
        "`lift`) and holds against gravity. The config has no `[payload_capacity]` table, so the "
        "notebook gives one to `evaluate` (a map would take it from the config file)."
    ),
    new_code_cell(
        "import numpy as np\n"
        "import polars as pl\n"
        "import pipeline as dc\n"
        "from pipeline.model.levels import PayloadCapacity\n\n"
        "cfg = dc.load_config('panda')\n"
        "rng = np.random.default_rng(0)\n"
        "q = rng.uniform(cfg.robot.lower, cfg.robot.upper, size=(400, cfg.robot.n))   # rad, within the joint limits\n"
        "cap = dc.evaluate(cfg.robot, q, cfg.actuator_set('original'), velocity=True, points=cfg.points,\n"
        "                  payload_capacity=PayloadCapacity(bound=20.0, tolerance=1e-3))\n"
        "df = cap.to_polars()\n"
        "df.select(pl.len(), pl.col('payload_max_hold').median(), pl.col('payload_max_lift').median(),\n"
        "          pl.col('payload_max_lift').null_count().alias('lift_infeasible'))"
    ),
    new_markdown_cell(
        "The payload capacity m_max of the point `lift` [kg] at the flange positions, seen from above and from the side."
    ),
    new_code_cell(
        "import matplotlib.pyplot as plt\n"
        "from IPython.display import Image\n"
        "from pipeline.viz.compare import png_bytes   # a figure as PNG bytes, shown inline\n\n"
        "m = df['payload_max_lift'].fill_null(np.nan).to_numpy()\n"
        "fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))\n"
        "for ax, (a, b) in zip(axes, [('op_x', 'op_y'), ('op_x', 'op_z')]):\n"
        "    sc = ax.scatter(df[a], df[b], c=m, s=10, cmap='viridis')\n"
        "    ax.set_xlabel(f'{a[-1]} [m]'); ax.set_ylabel(f'{b[-1]} [m]'); ax.set_aspect('equal')\n"
        "fig.colorbar(sc, ax=axes, label='m_max, lift at 2 m/s² [kg]')\n"
        "Image(png_bytes(fig))"
    ),
    new_code_cell(
        "df.group_by('payload_limiting_lift').agg(pl.len().alias('configs'), pl.col('payload_max_lift').median())"
        ".sort('configs', descending=True)"
    ),
    new_markdown_cell(
        "The limiting actuator at m_max (null: the 20 kg bound was reached). For the whole grid, put a "
        "`[payload_capacity]` table in a copy of the config (`python -m pipeline init panda --to FILE`), "
        "`map` it, and `plot` draws the payload map (`figures/payload_map_<set>.png`)."
    ),
]

OWN_ARM = [
    new_markdown_cell(
        "# Your own arm from a URDF\n\n"
        "An arm that is not built in: Universal Robots' UR3 from example-robot-data (installed with "
        "dcmap, no download). `init --urdf` writes a run config that maps with no edit (the URDF's "
        "`effort`/`velocity` limits as the actuators), then `map`, `stats` and a query of the "
        "capability, the commands of [Your own arm](../own-arm.md) with a small grid "
        "(`--samples 500`; the written default is 20 000). Each command runs as `python -m pipeline` "
        "in a temporary directory."
    ),
    new_code_cell(
        "import subprocess\n"
        "import sys\n"
        "import tempfile\n\n"
        "work = tempfile.mkdtemp()\n\n\n"
        "def dcmap(*args):\n"
        '    """python -m pipeline ARGS in the work directory; prints what it prints."""\n'
        "    r = subprocess.run([sys.executable, '-m', 'pipeline', *args], cwd=work, capture_output=True, text=True)\n"
        "    print(r.stdout + r.stderr, end='')\n"
        "    r.check_returncode()\n\n\n"
        "dcmap('init', '--urdf', 'erd:ur_description/urdf/ur3_robot.urdf', '--frame', 'tool0',\n"
        "      '--to', 'ur3.toml', '--samples', '500')"
    ),
    new_code_cell(
        "dcmap('map', 'ur3.toml', '--out', 'out', '--scheduler', 'sync', '-q')\n"
        "dcmap('stats', 'ur3.toml', '--out', 'out', '--scheduler', 'sync', '-q')"
    ),
    new_markdown_cell(
        "The median over the configurations of the largest linear acceleration the arm reaches in "
        "every direction at rest, ‖v̇‖_b [m/s²], and of the largest force in every direction, "
        "‖F‖_b [N] (SQL over the `capability` dataset)."
    ),
    new_code_cell(
        "dcmap('query', 'out', 'SELECT count(*) AS configs, round(median(acc_lin_max), 1) AS acc_lin_median_m_s2, '\n"
        "      'round(median(force_max), 0) AS force_median_N FROM capability')"
    ),
    new_markdown_cell(
        "The actuators came from the URDF's `<limit effort velocity>`: peak torque [N·m] and speed "
        "limit [rad/s] joint by joint, joint-side (gear ratio 1), full torque up to the limit "
        "(`flat`). The limiting actuator of ‖v̇‖_b, counted over the configurations, says which of "
        "them to upgrade first."
    ),
    new_code_cell(
        "import polars as pl\n"
        "import pipeline as dc\n\n"
        "cfg = dc.load_config(f'{work}/ur3.toml')\n"
        "acts = pl.DataFrame(\n"
        "    [(a.name, a.peak_torque, a.max_speed, a.speed_torque) for a in cfg.robot.actuators.actuators],\n"
        "    schema=['joint', 'peak_torque_Nm', 'max_speed_rad_s', 'speed_torque'], orient='row')\n"
        "cap = dc.open_run(f'{work}/out').capability\n"
        "limiting = cap.group_by('limiting_lin').agg(pl.len().alias('limits_acc_lin')).collect()\n"
        "(acts.with_row_index('actuator', offset=1).with_columns(pl.col('actuator').cast(pl.Int32))\n"
        " .join(limiting, left_on='actuator', right_on='limiting_lin', how='left')\n"
        " .with_columns(pl.col('limits_acc_lin').fill_null(0)))"
    ),
]


def write() -> list[Path]:
    out = []
    for name, cells in (("seed000_redesign", SEED000), ("panda_payload", PANDA), ("own_arm_urdf", OWN_ARM)):
        nb = new_notebook(cells=cells)
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        p = HERE / f"{name}.ipynb"
        nbformat.write(nb, p)
        out.append(p)
    return out


if __name__ == "__main__":
    for p in write():
        print(p)
