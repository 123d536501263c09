"""The report copies each section's pictures from the run its ``Picture`` names (``where``: extra
overrides the job must have, e.g. the K = 30 job of the cylinder sweep, not K = 0)."""

from __future__ import annotations

from tric.reports.report import SECTIONS, Picture, Section, _copy_pictures


def _job(tmp, name, overrides, payload):
    d = tmp / name
    d.mkdir()
    (d / "grasps_tric.png").write_bytes(payload)
    return {"dir": str(d), "overrides": overrides}


def test_picture_where_picks_the_matching_job(tmp_path):
    jobs = [_job(tmp_path, "0_K=0,seed=0", {"experiment": "cylinder", "model.K": "0", "seed": "0"}, b"k0"),
            _job(tmp_path, "3_K=30,seed=0,scenes=cylinder_shifted",
                 {"experiment": "cylinder", "model.K": "30", "seed": "0", "eval.scenes": "cylinder_shifted"}, b"shifted"),
            _job(tmp_path, "3_K=30,seed=0", {"experiment": "cylinder", "model.K": "30", "seed": "0"}, b"k30")]
    out = tmp_path / "out"
    out.mkdir()
    pic = Picture("cylinder", "grasps_tric.png", "p.png", "TRIC K = 30", where=(("model.K", "30"), ("eval.scenes", "None")))
    found = _copy_pictures(Section("cylinder", "Cylinders", ("cylinder",), pictures=(pic,)), jobs, out)
    assert found == [("p.png", "TRIC K = 30")] and (out / "p.png").read_bytes() == b"k30"
    unfiltered = Picture("cylinder", "grasps_tric.png", "q.png", "first job")   # no where: the first seed-0 job
    _copy_pictures(Section("cylinder", "Cylinders", ("cylinder",), pictures=(unfiltered,)), jobs, out)
    assert (out / "q.png").read_bytes() == b"k0"


def test_the_cylinder_section_shows_the_k30_grasps():
    (sec,) = [s for s in SECTIONS if s.key == "cylinder"]
    assert any(dict(p.where).get("model.K") == "30" for p in sec.pictures)
