"""In-air restart records: fresh vs stale, clean stop, garbage never trusted."""
import json
import time

from quad_common.resume import ResumeRecord


def test_fresh_record_is_read_back_and_a_clean_stop_is_not(tmp_path):
    r = ResumeRecord(str(tmp_path / "n.resume"), max_age=5.0)
    assert r.read_fresh()[0] is None                     # nothing written yet
    assert r.write(state=1, gyro_bias=[0.001, -0.002, 0.0]) is None
    rec, age = ResumeRecord(r.path, 5.0).read_fresh()      # what a restarted node reads
    assert rec["state"] == 1 and 0.0 <= age < 1.0
    assert ResumeRecord.vector(rec, "gyro_bias") == (0.001, -0.002, 0.0)
    r.stopped()
    assert r.read_fresh()[0] is None


def test_stale_and_garbage_records_are_ignored(tmp_path):
    p = tmp_path / "n.resume"
    p.write_text(json.dumps({"state": 1, "wall": time.time() - 10.0}))
    assert ResumeRecord(str(p), max_age=5.0).read_fresh()[0] is None
    for junk in ("{", "[]", json.dumps({"state": 1}), json.dumps({"wall": "x"})):
        p.write_text(junk)
        assert ResumeRecord(str(p), max_age=5.0).read_fresh()[0] is None
    assert ResumeRecord.vector({"b": [1.0, float("nan"), 0.0]}, "b") is None
    assert ResumeRecord.vector({"b": [1.0, "x", 0.0]}, "b") is None
    assert ResumeRecord.vector({"b": [1.0, 2.0]}, "b") is None
    assert ResumeRecord.vector(None, "b") is None


def test_disabled_and_unwritable(tmp_path):
    off = ResumeRecord("", 5.0)
    assert not off.enabled and off.write(state=1) is None and off.read_fresh()[0] is None
    bad = ResumeRecord(str(tmp_path / "no" / "such" / "dir" / "n.resume"), 5.0)
    assert bad.write(state=1) is not None and bad.errors == 1
