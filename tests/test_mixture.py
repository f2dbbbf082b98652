"""Mixtures: --dataset parsing, natural vs α weights, exact-proportion sampling, camera formats, GR00T export."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handprior.data import v21
from handprior.data.mixture import (
    DatasetEntry,
    MixtureSampler,
    apply_camera_format,
    effective_weights,
    export_groot_mixture,
    format_effective_weights,
    mixture_weights,
    parse_dataset_args,
    save_effective_weights,
)


def fake_dataset(root: Path, cameras: str) -> Path:
    """A directory with just the meta files the mixture reads (no episodes needed)."""
    spec = v21.DatasetSpec(20.0, v21.parse_cameras(cameras), (64, 64))
    (root / "meta").mkdir(parents=True)
    (root / "meta/info.json").write_text(json.dumps(spec.info(0, 0)))
    (root / "meta/modality.json").write_text(json.dumps(v21.modality_json(spec.cameras)))
    return root


@pytest.fixture
def sim_and_real(tmp_path: Path) -> tuple[Path, Path]:
    return fake_dataset(tmp_path / "P_sim", "high,wrist"), fake_dataset(tmp_path / "P_real", "high")


def test_parse_defaults_and_suffixes(sim_and_real) -> None:
    sim, real = sim_and_real
    entries = parse_dataset_args([str(sim), str(real)])
    assert entries == [DatasetEntry(sim, "W", True), DatasetEntry(real, "H", False)]
    explicit = parse_dataset_args([f"{sim}:H", f"{real}:Z"])
    assert explicit == [DatasetEntry(sim, "H", True), DatasetEntry(real, "Z", False)]
    assert DatasetEntry.parse("/data/a:b", target_task=False, has_wrist=False).path == Path("/data/a:b")
    with pytest.raises(ValueError, match=r"P_real has no cam_left_wrist / cam_right_wrist videos; use :H"):
        parse_dataset_args([str(sim), f"{real}:W"])
    with pytest.raises(ValueError, match="no meta/info.json"):
        parse_dataset_args([str(sim.parent / "missing")])


def test_natural_weights_follow_frame_counts() -> None:
    entries = [DatasetEntry(Path("sim"), "W", True), DatasetEntry(Path("real"), "Z", False)]
    assert mixture_weights(entries, [450, 550]) == pytest.approx([0.45, 0.55])


def test_sim_ratio_fixes_the_target_share() -> None:
    entries = [
        DatasetEntry(Path("sim"), "W", True),
        DatasetEntry(Path("task7_a"), "Z", False),
        DatasetEntry(Path("task7_b"), "Z", False),
    ]
    weights = mixture_weights(entries, [1000, 3000, 6000], sim_ratio=0.455)
    assert weights == pytest.approx([0.455, 0.545 / 3, 0.545 * 2 / 3])
    assert mixture_weights(entries, [1000, 3000, 6000]) == pytest.approx([0.1, 0.3, 0.6])
    with pytest.raises(ValueError, match="every dataset is the target task"):
        mixture_weights(entries[:1], [1000], sim_ratio=0.455)
    with pytest.raises(ValueError, match="must lie in"):
        mixture_weights(entries, [1, 2, 3], sim_ratio=1.5)
    with pytest.raises(ValueError, match="task7_a: has no frames"):
        mixture_weights(entries, [1000, 0, 6000])


def test_sampler_draws_exact_proportions() -> None:
    weights = [0.455, 0.3, 0.2, 0.045]
    lengths = [[120, 80, 200], [50] * 7, [300], [10, 20, 30, 40]]
    draws = MixtureSampler(lengths, weights, seed=7).draw(100_000)
    shares = np.bincount(draws[:, 0], minlength=4) / len(draws)
    np.testing.assert_allclose(shares, weights, rtol=0.01)
    for d, episode_lengths in enumerate(lengths):
        mine = draws[draws[:, 0] == d]
        assert np.all(mine[:, 2] < np.asarray(episode_lengths)[mine[:, 1]])
        episode_shares = np.bincount(mine[:, 1], minlength=len(episode_lengths)) / len(mine)
        np.testing.assert_allclose(episode_shares, np.asarray(episode_lengths) / sum(episode_lengths), atol=0.02)


def test_sampler_is_deterministic_per_seed() -> None:
    lengths, weights = [[40, 60], [30]], [0.6, 0.4]
    a = MixtureSampler(lengths, weights, seed=3).draw(5000)
    split = MixtureSampler(lengths, weights, seed=3)
    np.testing.assert_array_equal(a, np.concatenate([split.draw(1234), split.draw(3766)]))
    assert not np.array_equal(a, MixtureSampler(lengths, weights, seed=4).draw(5000))


def test_zero_weight_datasets_are_never_drawn() -> None:
    draws = MixtureSampler([[10], [10]], [1.0, 0.0], seed=0).draw(3000)
    assert set(draws[:, 0]) == {0}


def images(prefix: str = "") -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    cameras = ("cam_high", "cam_left_wrist", "cam_right_wrist")
    return {prefix + c: rng.integers(0, 256, (2, 32, 32, 3), dtype=np.uint8) for c in cameras}


@pytest.mark.parametrize("prefix", ["", "observation.images."])
def test_camera_formats(prefix: str) -> None:
    full = images(prefix)
    before = {k: v.copy() for k, v in full.items()}
    high_key = prefix + "cam_high"
    wrists = [prefix + "cam_left_wrist", prefix + "cam_right_wrist"]

    h = apply_camera_format(full, "H")
    assert list(h) == [high_key]
    np.testing.assert_array_equal(h[high_key], before[high_key])

    w = apply_camera_format(full, "W")
    assert sorted(w) == sorted(full)
    for k in full:
        np.testing.assert_array_equal(w[k], before[k])

    for source in (full, {high_key: full[high_key]}):  # Z: with or without wrist images in the dataset
        z = apply_camera_format(source, "Z")
        assert sorted(z) == sorted([high_key, *wrists])
        np.testing.assert_array_equal(z[high_key], before[high_key])
        for k in wrists:
            assert z[k].shape == before[high_key].shape and z[k].dtype == np.uint8 and not z[k].any()
    for k in full:  # the input is left alone
        np.testing.assert_array_equal(full[k], before[k])

    with pytest.raises(ValueError, match="camera format W needs"):
        apply_camera_format({high_key: full[high_key]}, "W")


def test_effective_weights_printed_and_saved(tmp_path: Path) -> None:
    entries = [DatasetEntry(Path("sim"), "W", True), DatasetEntry(Path("real"), "Z", False)]
    report = effective_weights(entries, [300, 700], sim_ratio=0.455)
    assert report["mode"] == "reweighted" and report["target_share"] == pytest.approx(0.455)
    assert [d["natural_share"] for d in report["datasets"]] == pytest.approx([0.3, 0.7])
    assert report["natural_target_share"] == pytest.approx(0.3)
    text = format_effective_weights(report)
    assert "45.50%  sim:W" in text and "54.50%  real:Z" in text and "(natural 30.00%)" in text
    path = save_effective_weights(report, tmp_path / "ckpt/mixture.json")
    assert json.loads(path.read_text()) == report


def test_groot_export(sim_and_real, tmp_path: Path) -> None:
    sim, real = sim_and_real
    entries = [DatasetEntry(sim, "W", True), DatasetEntry(real, "Z", False)]
    export = export_groot_mixture(entries, [0.455, 0.545], tmp_path / "groot_mixture.json")
    assert json.loads((tmp_path / "groot_mixture.json").read_text()) == export
    assert export["balance_dataset_weights"] is False
    sim_part, real_part = export["datasets"]
    assert sim_part["path"] == str(sim.resolve()) and (sim_part["share"], real_part["share"]) == (0.455, 0.545)
    # GR00T N1.5's LeRobotMixtureDataset needs one weight of exactly 1.0 (its "primary" dataset) and normalises
    # the rest itself: the largest share becomes 1.0 and the proportions stay those of the shares
    assert real_part["weight"] == 1.0 and sim_part["weight"] == pytest.approx(0.455 / 0.545, rel=1e-15)
    assert list(sim_part["modality"]["video"]) == ["cam_high", "cam_left_wrist", "cam_right_wrist", "rs_view"]
    assert real_part["zero_filled_video"] == ["cam_left_wrist", "cam_right_wrist"]
    assert list(real_part["modality"]["video"]) == ["cam_high", "rs_view"]
    assert real_part["modality"]["state"]["right_hand"] == {"start": 21, "end": 28}
