"""``visynth dataset info``: counts, sizes, splits and failures from the manifest, and a contact sheet
(RGB + depth of one frame per sampled sequence) so a glance shows what was made."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from visynth.base.io import atomic_path
from visynth.sim.dataset.manifest import Manifest, SequenceRecord, load_manifest
from visynth.sim.sequence.reader import load_sequence


@dataclass(frozen=True)
class SplitInfo:
    name: str
    scenes: int
    sequences: int
    complete: int
    failed: int
    pending: int
    frames: int  # frames of the complete sequences
    bytes: int  # on disk, complete sequences


@dataclass(frozen=True)
class DatasetInfo:
    root: Path
    config_hash: str
    families: dict[str, int]  # family entry -> scenes
    splits: tuple[SplitInfo, ...]
    failures: tuple[tuple[str, int, str], ...]  # (sequence id, attempts, error)

    @property
    def total(self) -> SplitInfo:
        s = self.splits
        return SplitInfo(
            "total",
            *(
                sum(getattr(x, k) for x in s)
                for k in ("scenes", "sequences", "complete", "failed", "pending", "frames", "bytes")
            ),
        )


def dataset_info(root: str | Path) -> DatasetInfo:
    root = Path(root)
    m = load_manifest(root)
    splits = []
    for name, scene_ids in m.splits.items():
        recs = [r for r in m.sequences if r.split == name]
        done = [r for r in recs if r.status == "complete"]
        splits.append(
            SplitInfo(
                name,
                len(scene_ids),
                len(recs),
                len(done),
                sum(r.status == "failed" for r in recs),
                sum(r.status == "pending" for r in recs),
                sum(r.frames for r in done),
                sum(r.bytes or 0 for r in done),
            )
        )
    families = {f["name"]: f["scenes"] for f in m.config["families"]}
    failures = tuple((r.id, r.attempts, r.error or "") for r in m.sequences if r.status == "failed")
    return DatasetInfo(root, m.config_hash, families, tuple(splits), failures)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)


def format_info(info: DatasetInfo) -> str:
    lines = [
        f"{info.root}: config hash {info.config_hash}; scene families "
        + ", ".join(f"{k} ({v} scenes)" for k, v in info.families.items()),
        f"{'split':<8}{'scenes':>8}{'sequences':>11}{'complete':>10}{'failed':>8}{'pending':>9}{'frames':>9}{'size':>12}",
    ]
    for s in (*info.splits, info.total):
        lines.append(
            f"{s.name:<8}{s.scenes:>8}{s.sequences:>11}{s.complete:>10}{s.failed:>8}{s.pending:>9}"
            f"{s.frames:>9}{_size(s.bytes):>12}"
        )
    if info.failures:
        lines.append(f"{len(info.failures)} failed sequence(s):")
        lines += [f"  {sid} (after {attempts} attempts): {error}" for sid, attempts, error in info.failures]
    return "\n".join(lines)


def sheet_sequences(manifest: Manifest, max_sequences: int) -> list[SequenceRecord]:
    """Complete sequences, evenly spread over the manifest's order (so every split and family shows)."""
    done = [r for r in manifest.sequences if r.status == "complete"]
    if len(done) <= max_sequences:
        return done
    return [done[int(i)] for i in np.linspace(0, len(done) - 1, max_sequences).round()]


def contact_sheet(root: str | Path, out_png: str | Path, max_sequences: int = 8) -> list[SequenceRecord]:
    """One row per sampled sequence: its middle frame's RGB and depth. Returns the sequences shown."""
    matplotlib.use("Agg")
    root, out_png = Path(root), Path(out_png)
    shown = sheet_sequences(load_manifest(root), max_sequences)
    rows = max(1, len(shown))
    fig, axes = plt.subplots(rows, 2, figsize=(7.0, 2.6 * rows), squeeze=False)
    for ax_rgb, ax_depth in axes:
        ax_rgb.axis("off")
        ax_depth.axis("off")
    if not shown:
        axes[0][0].text(0.5, 0.5, "no complete sequence yet", ha="center", va="center")
    for (ax_rgb, ax_depth), r in zip(axes, shown):
        seq = load_sequence(r.path(root))
        k = len(seq) // 2
        frame = seq[k]
        ax_rgb.imshow(frame.rgb)
        ax_rgb.set_title(f"{r.id}  frame {k}", fontsize=7, loc="left")
        depth = np.where(frame.depth > 0, frame.depth, np.nan)
        im = ax_depth.imshow(depth, cmap="turbo")
        ax_depth.set_title("depth [m] (white: none)", fontsize=7)
        fig.colorbar(im, ax=ax_depth, fraction=0.04)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return shown
