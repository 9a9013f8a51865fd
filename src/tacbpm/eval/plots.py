"""Figures: learning curves from runs' MCAP logs, and the latent t-SNE of prior samples vs executed latents."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tacbpm.logging.mcap_log import read_run_scalars

DEFAULT_CURVES = ("Train/mean_reward", "Attempts/success_rate", "Train/mean_episode_length")


def plot_learning_curves(
    runs: dict[str, str | Path],
    out: str | Path,
    *,
    tags: tuple[str, ...] = DEFAULT_CURVES,
    x: str = "Perf/env_steps",
    smoothing: int = 5,
) -> Path:
    """One panel per tag, one line per run (x: environment steps when logged, else iteration); PNG.

    Args:
        runs: Label -> run folder.
        out: Output PNG path.
        tags: Scalar tags to plot.
        x: Tag of the x axis (falls back to the iteration number).
        smoothing: Moving-average window [iterations].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(tags), figsize=(4.2 * len(tags), 3.2), squeeze=False)
    for label, run in runs.items():
        scalars = read_run_scalars(run)
        xs = scalars.get(x)
        for ax, tag in zip(axes[0], tags, strict=True):
            series = scalars.get(tag)
            if not series:
                continue
            its = np.array(sorted(series))
            ys = np.array([series[i] for i in its])
            if smoothing > 1 and len(ys) >= smoothing:
                ys = np.convolve(ys, np.ones(smoothing) / smoothing, mode="valid")
                its = its[smoothing - 1 :]
            xv = np.array([xs[i] for i in its]) if xs and all(i in xs for i in its) else its
            ax.plot(xv, ys, label=label)
    for ax, tag in zip(axes[0], tags, strict=True):
        ax.set_title(tag, fontsize=9)
        ax.set_xlabel("environment steps" if x else "iteration")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="lower center", ncol=min(4, len(runs)), fontsize=8)
    fig.subplots_adjust(bottom=0.3)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_latent_tsne(
    prior_latents: np.ndarray,
    task_latents: dict[str, np.ndarray],
    out: str | Path,
    *,
    seed: int = 0,
    max_points: int = 2000,
) -> Path:
    """t-SNE (scikit-learn) of sphere-prior latent samples (grey) and executed downstream latents (coloured); PNG.

    Args:
        prior_latents: z ~ p(z | h) on sphere states, (n, latent_dim).
        task_latents: Label -> executed z_task = μ_prior + Δz, (m, latent_dim).
        out: Output PNG path.
        seed: t-SNE seed.
        max_points: Subsample each set to at most this many points.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.manifold import TSNE

    rng = np.random.default_rng(seed)

    def sub(a: np.ndarray) -> np.ndarray:
        return a[rng.choice(len(a), size=min(len(a), max_points), replace=False)]

    sets = [("sphere prior", sub(np.asarray(prior_latents)))] + [
        (k, sub(np.asarray(v))) for k, v in task_latents.items()
    ]
    data = np.concatenate([s for _, s in sets])
    emb = TSNE(
        n_components=2, perplexity=min(30.0, max(5.0, len(data) / 20)), random_state=seed, init="pca"
    ).fit_transform(data)
    fig, ax = plt.subplots(figsize=(5, 5))
    start = 0
    for k, (label, s) in enumerate(sets):
        e = emb[start : start + len(s)]
        start += len(s)
        ax.scatter(e[:, 0], e[:, 1], s=3, alpha=0.35 if k == 0 else 0.6, color="0.6" if k == 0 else None, label=label)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(fontsize=8, markerscale=3)
    ax.set_title("latent t-SNE")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
