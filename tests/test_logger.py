"""MetricLogger: the CSV a run writes, resumed, truncated and corrected in place (no TensorBoard)."""
import csv

from skill_critic_ros.core.logger import MetricLogger


def read(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames), [{k: v for k, v in r.items() if k != "wall_time"} for r in reader]


def test_new_columns_widen_the_header_and_a_resumed_logger_appends_to_the_same_rows(tmp_path):
    log = MetricLogger(tmp_path, tensorboard=False)
    log.log(10, {"a": 1.0})
    log.log(20, {"a": 2.0, "b": 0.5})  # a new column: the whole file is rewritten with it
    columns, rows = read(tmp_path / "metrics.csv")
    assert columns == ["step", "wall_time", "a", "b"]
    assert rows == [{"step": "10", "a": "1.0", "b": ""}, {"step": "20", "a": "2.0", "b": "0.5"}]
    MetricLogger(tmp_path, tensorboard=False).log(30, {"b": 1.5})
    assert read(tmp_path / "metrics.csv")[1][-1] == {"step": "30", "a": "", "b": "1.5"}


def test_truncate_after_keeps_the_rows_to_the_step(tmp_path):
    log = MetricLogger(tmp_path, tensorboard=False)
    for step in (10, 20, 20, 30):
        log.log(step, {"a": float(step)})
    MetricLogger(tmp_path, tensorboard=False).truncate_after(20)
    assert [r["step"] for r in read(tmp_path / "metrics.csv")[1]] == ["10", "20", "20"]


def test_update_step_overwrites_only_the_filled_cells_of_that_step(tmp_path):
    log = MetricLogger(tmp_path, tensorboard=False)
    log.log(10, {"x": 1.0, "eval/return": 3.0})
    log.log(20, {"x": 2.0})
    log.log(20, {"eval/return": 4.0, "eval/success": 0.0})
    log.log(30, {"x": 3.0, "eval/return": 5.0})
    later = MetricLogger(tmp_path, tensorboard=False)  # as fork_run does: from the file on disk
    assert later.has_value(20, "eval/return") and not later.has_value(20, "eval/length")
    assert not later.has_value(10, "eval/success") and not later.has_value(25, "x")
    n = later.update_step(20, {"eval/return": 9.0, "eval/success": 1.0, "eval/length": 7.0, "x": float("nan")})
    assert n == 2  # the row with x, the row with the evaluation; eval/length was never logged at 20
    columns, rows = read(tmp_path / "metrics.csv")
    assert columns == ["step", "wall_time", "x", "eval/return", "eval/success"]
    assert rows == [
        {"step": "10", "x": "1.0", "eval/return": "3.0", "eval/success": ""},
        {"step": "20", "x": "nan", "eval/return": "", "eval/success": ""},
        {"step": "20", "x": "", "eval/return": "9.0", "eval/success": "1.0"},
        {"step": "30", "x": "3.0", "eval/return": "5.0", "eval/success": ""},
    ]
    assert later.update_step(40, {"x": 0.0}) == 0  # no row at that step: nothing written
    assert not (tmp_path / "metrics.csv.tmp").exists()
    later.log(40, {"x": 4.0})  # the logger goes on after the correction
    assert read(tmp_path / "metrics.csv")[1][-1]["x"] == "4.0"
