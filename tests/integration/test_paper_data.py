"""The bundled Richards & Singh data sets: format, and the internal consistency of Tables 1-3.

Every check here could fail on a transcription error: differences against their columns,
the k_d and c columns against one dynamic mass, beta against Table 1, the nesting of the
published R^2, the cell-by-cell provenance against the tables.
"""

import math

import numpy as np
import pytest

from calib.paper import (
    PAPER_DATASETS,
    bundled_dataset,
    load_bundled,
    provenance,
    published_table,
)
from sim.dataset import read_dataset, rig_from_dataset
from sim.errors import ParameterError
from sim.sdof import effective_stiffness, natural_frequency_hz

ISOLATORS = (1, 2, 3)
ROUND_F = 0.05        # Hz: half a unit of the printed 0.1 Hz
ROUND_K = 50.0        # N/m: half of the printed 0.1 kN/m
STATUSES = {"printed", "assigned", "derived", "sign-restored", "text", "missing"}


def _t2(i):
    return published_table(f"sdof-isolator-{i}", "table2")


def _t3(i):
    return published_table(f"mdof-isolator-{i}", "table3")


@pytest.mark.parametrize("name", PAPER_DATASETS)
def test_every_bundled_set_reads(name):
    ds = read_dataset(bundled_dataset(name))
    assert ds.name == name
    assert ds.rig.kind == name.split("-")[0]
    assert ds.modal is not None and ds.runs == ()
    assert ds.description and "docs/paper-data.md" in ds.description
    assert ds.rig.m1_kg == pytest.approx(1.330)
    if ds.rig.kind == "mdof":
        b = ds.rig.beam
        assert (b.length_m, b.width_m, b.thickness_m) == (0.670, 0.100, 0.00956)
        assert set(b.meta["nominal"]) == {"youngs_modulus_pa", "density_kg_m3"}
        assert ds.rig.m2.mass_kg == 6.7 and ds.rig.m2.rotary_inertia is None  # I2 unknown
        assert ds.rig.isolator.location_m == pytest.approx(b.length_m / 2)
    else:
        assert isinstance(rig_from_dataset(ds).k_d, float)


def test_unknown_bundled_name_lists_the_valid_ones():
    with pytest.raises(ParameterError, match="sdof-isolator-1"):
        bundled_dataset("sdof-isolator-4")


@pytest.mark.parametrize("i", ISOLATORS)
def test_table2_differences_match_their_columns(i):
    t = _t2(i)
    # differences of values rounded to 0.1 may differ from the printed difference by 0.1
    assert np.all(np.abs(t["delta_f_n_hz"] - (t["f_n_hz"] - t["f_n_hz"][0])) <= 0.1 + 1e-9)
    dz = t["damping_ratio"] - t["damping_ratio"][0]
    assert np.all(np.abs(t["delta_damping_ratio"] - dz) <= 0.001 + 1e-12)
    assert np.all(np.diff(t["f_n_hz"]) <= 0)  # softening with level (§4)
    assert np.all(np.diff(t["level_rms_n"]) > 0)


def _feasible_md(k_lo, k_hi, f_lo, f_hi, factor):
    """Interval of m_d with k = m_d (factor f)^2 for all rows, each within rounding."""
    lo = np.max(k_lo / (factor * f_hi) ** 2)
    hi = np.min(k_hi / (factor * f_lo) ** 2)
    return lo, hi


def _all_t2():
    cols = [_t2(i) for i in ISOLATORS]
    return {k: np.concatenate([c[k] for c in cols]) for k in cols[0]}


def test_table2_kd_is_one_dynamic_mass_times_omega_squared():
    """Printed k_d = m_d (2 pi f_n)^2 for all 15 rows with one m_d within rounding.

    m_d must round to the caption's 1.3 kg, and the bundled m1 must lie in the interval.
    """
    t = _all_t2()
    k, f = t["k_d_n_per_m"], t["f_n_hz"]
    lo, hi = _feasible_md(k - ROUND_K, k + ROUND_K, f - ROUND_F, f + ROUND_F, 2 * math.pi)
    assert lo < hi, (lo, hi)
    assert 1.25 <= lo and hi < 1.35
    m1 = load_bundled("sdof-isolator-1").rig.m1_kg
    assert lo <= m1 <= hi
    # the caption's rounded 1.3 kg alone does not reproduce the column (2 % off)
    assert np.max(np.abs(1.3 * (2 * math.pi * f) ** 2 - k) - ROUND_K - 2 * 1.3 * (
        2 * math.pi) ** 2 * f * ROUND_F) > 0


def test_table2_c_is_2_zeta_md_fn_in_hertz_not_si():
    t = _all_t2()
    c, z, f = t["c_printed"], t["damping_ratio"], t["f_n_hz"]
    c_lo, c_hi = c - 0.05, c + 0.05
    z_lo, z_hi = z - 0.0005, z + 0.0005

    def interval(factor):
        return (np.max(c_lo / (2 * z_hi * factor * (f + ROUND_F))),
                np.min(c_hi / (2 * z_lo * factor * (f - ROUND_F))))

    lo, hi = interval(1.0)          # c = 2 zeta m_d f_n[Hz]
    k = t["k_d_n_per_m"]
    klo, khi = _feasible_md(k - ROUND_K, k + ROUND_K, f - ROUND_F, f + ROUND_F, 2 * math.pi)
    assert max(lo, klo) < min(hi, khi)  # the same m_d explains k_d and c
    lo_si, hi_si = interval(2 * math.pi)  # c = 2 zeta m_d omega_n: would need m_d ~ 0.21 kg
    assert hi_si < 0.25 and not (lo_si <= 1.3 <= hi_si)


def test_table2_beta_is_kd_over_table1_ks():
    for i in ISOLATORS:
        t = _t2(i)
        fits = published_table(f"sdof-isolator-{i}", "static_fits")
        ks = fits["k1_n_per_m"][list(fits["model"]).index("Xi_11")]
        k = t["k_d_n_per_m"]
        r_lo = (k - ROUND_K) / (ks + ROUND_K)
        r_hi = (k + ROUND_K) / (ks - ROUND_K)
        beta = t["beta"]
        assert np.all((beta + 0.05 >= r_lo) & (beta - 0.05 <= r_hi)), (i, beta, r_lo, r_hi)


@pytest.mark.parametrize("i", ISOLATORS)
def test_table1_r_squared_nested(i):
    fits = published_table(f"sdof-isolator-{i}", "static_fits")
    r2 = {(int(a), int(b)): r for a, b, r in zip(fits["a"], fits["b"], fits["r_squared"],
                                                 strict=True)}
    assert r2[(1, 1)] == 0.0
    for a in (0, 1):
        assert r2[(a, 1)] <= r2[(a, 2)] <= r2[(a, 3)]
    for b in (1, 2, 3):
        assert r2[(0, b)] >= r2[(1, b)]
    # coefficients are SI: the line through the origin is tens of kN/m
    assert 1e3 < fits["k1_n_per_m"][0] < 1e6


@pytest.mark.parametrize("i", ISOLATORS)
def test_bundled_stiffness_is_computed_from_lowest_level(i):
    t = _t2(i)
    for kind in ("sdof", "mdof"):
        ds = load_bundled(f"{kind}-isolator-{i}")
        k = ds.rig.isolator.stiffness_n_per_m
        expected = effective_stiffness(ds.rig.m1_kg, t["f_n_hz"][0])
        assert k == pytest.approx(expected, abs=0.06)  # stored to 0.1 N/m
        assert abs(k - t["k_d_n_per_m"][0]) < ROUND_K + 2 * ds.rig.m1_kg * (
            2 * math.pi) ** 2 * t["f_n_hz"][0] * ROUND_F
    rig = rig_from_dataset(load_bundled(f"sdof-isolator-{i}"))
    # k stored to 0.1 N/m: |df/f| <= 0.05 / (2 k) < 3e-6
    assert natural_frequency_hz(rig) == pytest.approx(t["f_n_hz"][0], rel=3e-6)


@pytest.mark.parametrize("i", ISOLATORS)
def test_table3_differences_match_their_columns(i):
    t = _t3(i)
    for f, d in (("f1_hz", "delta_f1_hz"), ("f2_hz", "delta_f2_hz")):
        ok = ~np.isnan(t[f]) & ~np.isnan(t[d])
        assert np.all(np.abs(t[d][ok] - (t[f][ok] - t[f][0])) <= 1e-9), (f, t[f], t[d])
        assert np.all(np.diff(t[f][~np.isnan(t[f])]) <= 0)  # softening
    s = t["delta_f1_hz"] + t["delta_f2_hz"]
    ok = ~np.isnan(s) & ~np.isnan(t["sum_delta_hz"])
    assert np.all(np.abs(t["sum_delta_hz"][ok] - s[ok]) <= 1e-9)
    lev = t["level_rms_n"][~np.isnan(t["level_rms_n"])]
    assert np.all(np.diff(lev) > 0)


def test_mdof_total_shift_matches_sdof_shift():
    """§5, Fig. 11: Delta f1 + Delta f2 (m.d.o.f.) ~ Delta f_n (s.d.o.f.) at like levels."""
    for i in ISOLATORS:
        sdof = _t2(i)["delta_f_n_hz"][:4]  # the 4 lowest s.d.o.f. levels ~ m.d.o.f. levels
        mdof = _t3(i)["sum_delta_hz"]
        assert np.all(np.abs(mdof - sdof) < 0.35), (i, mdof, sdof)


def test_section5_statements_hold_in_table3():
    t1, t3 = _t3(1), _t3(3)
    assert t1["delta_f1_hz"][-1] == -0.5 and t1["delta_f2_hz"][-1] == -2.0
    assert t1["sum_delta_hz"][-1] == -2.5
    assert t3["delta_f1_hz"][-1] == -0.8 and np.all(t3["delta_f2_hz"] == 0.0)
    assert np.all(np.isnan(t3["damping_ratio_2"]))  # empty in the paper


@pytest.mark.parametrize("i", ISOLATORS)
def test_modal_csv_agrees_with_published_tables(i):
    m = load_bundled(f"sdof-isolator-{i}").modal
    t = _t2(i)
    np.testing.assert_array_equal(m.frequency_hz, t["f_n_hz"])
    np.testing.assert_allclose(m.damping_ratio, t["damping_ratio"], rtol=1e-12)
    np.testing.assert_allclose(m.level_rms_n, t["level_rms_n"], rtol=1e-12)
    m = load_bundled(f"mdof-isolator-{i}").modal
    t = _t3(i)
    f3 = np.isnan(m.level_rms_n)
    assert list(m.mode[f3]) == [3] and m.frequency_hz[f3][0] == 63.0
    known = ~np.isnan(t["level_rms_n"])
    for mode, f, z in ((1, "f1_hz", "damping_ratio_1"), (2, "f2_hz", "damping_ratio_2")):
        sel = (m.mode == mode) & ~f3
        np.testing.assert_allclose(m.level_rms_n[sel], t["level_rms_n"][known])
        np.testing.assert_array_equal(m.frequency_hz[sel], t[f][known])
        np.testing.assert_array_equal(np.isnan(m.damping_ratio[sel]), np.isnan(t[z][known]))


_T3_COLUMNS = {  # provenance column -> (published_table3 column, scale to SI / fraction)
    "level_rms_mN": ("level_rms_n", 1e-3), "f1_hz": ("f1_hz", 1.0),
    "delta_f1_hz": ("delta_f1_hz", 1.0), "f2_hz": ("f2_hz", 1.0),
    "delta_f2_hz": ("delta_f2_hz", 1.0), "sum_delta_hz": ("sum_delta_hz", 1.0),
    "zeta1_pct": ("damping_ratio_1", 1e-2), "zeta2_pct": ("damping_ratio_2", 1e-2),
}


@pytest.mark.parametrize("i", ISOLATORS)
def test_provenance_covers_every_table3_cell(i):
    prov = [p for p in provenance(f"mdof-isolator-{i}") if p["table"] == "Table 3"]
    t = _t3(i)
    assert len(prov) == 4 * len(_T3_COLUMNS)
    for p in prov:
        assert p["status"] in STATUSES
        col, scale = _T3_COLUMNS[p["column"]]
        v = t[col][int(p["row"]) - 1]
        if p["status"] == "missing":
            assert np.isnan(v) and p["note"]
        else:
            assert v == pytest.approx(float(p["value"]) * scale, rel=1e-12)
        if p["status"] not in ("printed", "missing"):
            assert p["note"], p  # every decision is explained
    decided = {(p["row"], p["column"]) for p in prov if p["status"] != "printed"}
    if i == 3:
        assert decided == {(str(r), "zeta2_pct") for r in range(1, 5)}
    if i == 2:
        assert decided == {(str(r), "delta_f2_hz") for r in range(1, 5)}
