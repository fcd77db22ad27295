"""Actuator catalogues: the shipped files load, bad catalogues are refused with one-line errors
(exit 2 through the CLI, nothing written), interpolation needs monotonic rows."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.errors import CatalogError
from pipeline.model.actuators import load_catalog
from tests.helpers import run_cli

REPO = Path(__file__).resolve().parents[2]
HEADER = "name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2]"


def test_shipped_catalogues_match_seed_table_2():
    full = load_catalog(REPO / "catalogs/seed001_table2.csv")
    assert len(full.entries) == 15
    assert list(full.peak_torque) == sorted(full.peak_torque)
    assert full["puma-1.69"].max_speed == 100 and full["puma-1.69"].rotor_inertia == pytest.approx(4.1e-4)
    assert full["new-0.1"].rotor_inertia == pytest.approx(9.4e-7)  # as printed
    assert len(load_catalog(REPO / "catalogs/seed001_table2_new.csv").entries) == 10
    load_catalog(REPO / "catalogs/seed001_table2_new_monotone.csv").check_monotonic()


BAD = {
    "negative torque": (HEADER + "\na,-1,100,1e-6\n", "peak_torque"),
    "zero speed": (HEADER + "\na,1,0,1e-6\n", "max_speed"),
    "negative inertia": (HEADER + "\na,1,100,-1e-6\n", "rotor_inertia"),
    "duplicate name": (HEADER + "\na,1,100,1e-6\na,2,100,1e-6\n", "duplicate actuator name"),
    "unknown column": (HEADER + ",colour\na,1,100,1e-6,red\n", "unknown column"),
    "missing column": ("name,peak_torque[N*m]\na,1\n", "missing column"),
    "wrong unit": (HEADER.replace("[N*m]", "[kN*m]") + "\na,1,100,1e-6\n", "unknown column"),
    "not a number": (HEADER + "\na,one,100,1e-6\n", "must be a number"),
    "ragged row": (HEADER + "\na,1,100\n", "expected 4 fields"),
    "empty": ("", "empty file"),
    "nan": (HEADER + "\na,nan,100,1e-6\n", "peak_torque"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_catalogues_are_refused(tmp_path, case):
    body, expect = BAD[case]
    p = tmp_path / "cat.csv"
    p.write_text(body)
    with pytest.raises(CatalogError) as err:
        load_catalog(p)
    assert expect in str(err.value) and str(p) in str(err.value) and "\n" not in str(err.value)


def test_non_monotonic_catalogue_refused_for_interpolation():
    with pytest.raises(CatalogError) as err:
        load_catalog(REPO / "catalogs/seed001_table2_new.csv").check_monotonic()
    assert "new-0.1" in str(err.value) and "rotor_inertia" in str(err.value)


def test_bad_catalogue_through_the_cli_exit_2_nothing_written(tmp_path, capsys):
    cat = tmp_path / "cat.csv"
    cat.write_text(BAD["duplicate name"][0])
    out = tmp_path / "sel"
    code, _, err = run_cli(["select", "puma560", "--catalog", str(cat), "--out", str(out)], capsys)
    assert code == 2 and "duplicate actuator name" in err and err.strip().count("\n") == 0
    assert not out.exists()
