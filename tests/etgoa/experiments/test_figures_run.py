"""A short `etgoa experiment performance`: its calibration costs in proportion (10 x episodes), and
every figure it lists is there as PNG and SVG."""
import json

from etgoa.cli import main as etgoa
from etgoa.commands.experiment import calibration_default


def test_calibration_default_is_proportional_and_capped():
    assert [calibration_default(n) for n in (1, 5, 100, 101, 10_000)] == [10, 50, 1000, 1000, 1000]


def test_a_short_run_calibrates_briefly_and_writes_svg_beside_each_png(tmp_path):
    rc = etgoa(["experiment", "performance", "--episodes", "2", "--seed", "1", "--rollouts", "30",
                "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["calibration"]["episodes"] == 20  # not the 1000 a full run uses
    pngs = [f for f in res["figures"] if f.endswith(".png")]
    assert {"deliveries.png", "map.png", "reliability.png"} <= set(pngs)
    for png in pngs:
        svg = png[:-4] + ".svg"
        assert svg in res["figures"] and "<svg" in (tmp_path / svg).read_text()
