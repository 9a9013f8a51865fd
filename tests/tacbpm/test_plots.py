import numpy as np

from tacbpm.eval.plots import plot_latent_tsne, plot_learning_curves
from tacbpm.logging.mcap_log import McapLogWriter


def test_learning_curves_png_from_mcap(tmp_path):
    runs = {}
    for name, slope in (("a", 1.0), ("b", 2.0)):
        run = tmp_path / name
        run.mkdir()
        w = McapLogWriter(str(run))
        for it in range(20):
            w.add_scalar("Train/mean_reward", slope * it, it)
            w.add_scalar("Episode_Termination/success", it / 20, it)
            w.add_scalar("Perf/env_steps", 1024 * (it + 1), it)
        w.stop()
        runs[name] = run
    out = plot_learning_curves(runs, tmp_path / "curves.png", tags=("Train/mean_reward", "Episode_Termination/success"))
    from PIL import Image

    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > 200 and img.shape[1] > 600
    assert (img.std(axis=(0, 1)) > 10).all()  # not a blank canvas


def test_latent_tsne_png(tmp_path):
    rng = np.random.default_rng(0)
    out = plot_latent_tsne(
        rng.normal(size=(300, 16)), {"block_03": rng.normal(1.0, 1.0, size=(200, 16))}, tmp_path / "tsne.png"
    )
    assert out.stat().st_size > 10_000
