"""Learning-curve helpers on synthetic run logs (the CSV layout TorchRL's CSVLogger writes)."""

import math

from formation.evaluation.curves import group_colors, main, plot_learning_curves, time_to_threshold


def fake_run(root, name, n_agents, success):
    run = root / name
    scalars = run / "logs" / "train" / "scalars"
    (scalars / "eval").mkdir(parents=True)
    (scalars / "time").mkdir(parents=True)
    (scalars / "eval" / "success.csv").write_text("".join(f"{1000 * (i + 1)},{v}\n" for i, v in enumerate(success)))
    (scalars / "time" / "minutes.csv").write_text("".join(f"{1000 * (i + 1)},{0.5 * (i + 1)}\n" for i in range(len(success))))
    (run / ".hydra").mkdir()
    (run / ".hydra" / "config.yaml").write_text(f"formation:\n  n_agents: {n_agents}\n")
    return run


def test_time_to_threshold_and_figures(tmp_path):
    a = fake_run(tmp_path, "a", 3, [0.0, 0.5, 0.95, 0.7])
    b = fake_run(tmp_path, "b", 5, [0.0, 0.1, 0.2, 0.3])
    assert time_to_threshold(a, 0.9) == (3000.0, 1.5)
    assert all(math.isnan(x) for x in time_to_threshold(b, 0.9))
    out = plot_learning_curves([a, b], tmp_path / "curves.png", names=("eval/success",), x="minutes")
    assert out.read_bytes()[:4] == b"\x89PNG"
    main(["time-vs-agents", str(a), str(b), "--out", str(tmp_path / "fig2.png")])
    assert (tmp_path / "fig2.png").read_bytes()[:4] == b"\x89PNG"
    main(["curves", str(a), str(b), "--compare", "--x", "minutes", "--metrics", "eval/success", "--out", str(tmp_path / "cmp.png")])
    assert (tmp_path / "cmp.png").read_bytes()[:4] == b"\x89PNG"


def test_seed_table_reports_frames_and_minutes_to_each_threshold(tmp_path):
    from formation.evaluation.curves import seed_table

    runs = [fake_run(tmp_path, f"s{i}", 3, curve) for i, curve in enumerate([[0.5, 0.92, 0.96, 0.96], [0.2, 0.5, 0.91, 0.97]])]
    row = seed_table({"two": runs}).splitlines()[2].split(" | ")
    # columns: label, seeds, min 90, min 95, frames 90 (M), frames 95 (M), best, final, last-quarter low / best
    assert row[1] == "2"
    assert row[2].endswith("worst 1.5") and row[3].endswith("worst 2")  # minutes: 0.5 per 1000 frames
    assert row[4].endswith("worst 0.003") and row[5].endswith("worst 0.004")
    assert row[7].startswith("0.965") and row[7].endswith("worst 0.96")  # final: each run's last evaluation


def test_every_group_gets_its_own_colour():
    for n in (3, 10, 12, 25):  # past the default cycle's 10, groups were dropped from the figure
        colors = [tuple(map(float, c)) if not isinstance(c, str) else c for c in group_colors(n)]
        assert len(colors) == n and len(set(colors)) == n, n


def test_seed_table_cut_at_a_frame_count_reads_the_run_as_if_it_had_stopped_there(tmp_path):
    from formation.evaluation.curves import seed_table

    # a dip at 5000 frames: inside the last quarter of the cut run (4000-6000 of 6000 frames), and
    # before the last quarter of the whole run (6000-8000 of 8000 frames)
    run = fake_run(tmp_path, "s0", 3, [0.5, 0.9, 1.0, 1.0, 0.5, 1.0, 1.0, 0.8])
    whole = seed_table({"g": [run]}).splitlines()[2].split(" | ")
    cut = seed_table({"g": [run]}, max_frames=6000).splitlines()[2].split(" | ")
    assert whole[8].startswith("0.80") and cut[8].startswith("0.50")  # last-quarter low / best
    assert whole[7].startswith("0.8") and cut[7].startswith("1")  # final: the last evaluation at or before the cut
    late = fake_run(tmp_path, "s1", 3, [0.0, 0.0, 0.0, 0.95])
    assert seed_table({"g": [late]}, max_frames=3000).splitlines()[2].split(" | ")[2] == "1 of 1 never"
