"""The paper's representation analysis of the learned robot prompts (Experiments, Fig. 3).

(a) cosine similarity of the pooled prompts c_k = mean over tokens of P_r^(k), as a matrix with
robot names (PNG + CSV); (b) t-SNE of every prompt token of every robot (scikit-learn), each
robot's tokens in one colour with its name at their centre.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from adamorph.io.atomic import atomic_output
from adamorph.model.checkpoint import Checkpoint
from adamorph.viz.plots import _pyplot, _save


def robot_prompts(checkpoint: Checkpoint) -> tuple[list[str], np.ndarray]:
    """Robot names and their prompt banks (K, L_p, d_model)."""
    model = checkpoint.model
    return list(model.robot_names), np.stack([p.detach().numpy() for p in model.robot_prompts])


def cosine_matrix(pooled: np.ndarray) -> np.ndarray:
    unit = pooled / np.maximum(np.linalg.norm(pooled, axis=1, keepdims=True), 1e-12)
    return unit @ unit.T


def token_embedding(tokens: np.ndarray, seed: int = 0) -> np.ndarray:
    """(K * L_p, 2) t-SNE of all prompt tokens."""
    from sklearn.manifold import TSNE  # noqa: PLC0415

    flat = tokens.reshape(-1, tokens.shape[-1])
    perplexity = float(min(30, max(2, (len(flat) - 1) // 3)))
    return TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=seed).fit_transform(flat)


def write_prompt_analysis(checkpoint: Checkpoint, folder: str | Path) -> list[Path]:
    """prompt_cosine.png, prompt_cosine.csv and prompt_tsne.png in ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names, tokens = robot_prompts(checkpoint)
    matrix = cosine_matrix(tokens.mean(axis=1))
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(names), 0.6 + 0.5 * len(names)))
    image = ax.imshow(matrix, cmap="viridis", vmin=min(0.0, float(matrix.min())), vmax=1.0)
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    for i in range(len(names)):
        for j in range(len(names)):
            ax.text(j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=6,
                    color="white" if matrix[i, j] < 0.6 else "black")
    fig.colorbar(image, ax=ax, fraction=0.04)
    ax.set_title(f"cosine similarity of pooled robot prompts ({checkpoint.name})", fontsize=9)
    fig.tight_layout()
    written = [_save(fig, folder / "prompt_cosine.png")]
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(["robot", *names])
    for name, row in zip(names, matrix):
        writer.writerow([name, *(f"{v:.6f}" for v in row)])
    with atomic_output(folder / "prompt_cosine.csv") as stream:
        stream.write(text.getvalue().encode())
    written.append(folder / "prompt_cosine.csv")
    points = token_embedding(tokens).reshape(len(names), tokens.shape[1], 2)
    fig, ax = plt.subplots(figsize=(8, 7))
    colours = plt.get_cmap("tab20")
    for k, name in enumerate(names):
        ax.scatter(points[k, :, 0], points[k, :, 1], s=14, color=colours(k % 20), label=name)
        centre = points[k].mean(axis=0)
        ax.text(centre[0], centre[1], name, fontsize=8, ha="center", va="bottom", weight="bold")
    ax.set_title(f"t-SNE of the {tokens.shape[1]} prompt tokens of each robot", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(fontsize=7, loc="best", ncol=2)
    fig.tight_layout()
    written.append(_save(fig, folder / "prompt_tsne.png"))
    return written
