"""The paper's published numbers (Wofk et al., ICRA 2023; the text is /work/shared/reference/000_2ff019f8ee941ae2.txt),
each with the exact setting it was measured in, so that a run of ours is shown beside the rows whose setting it shares.

Units as in the paper (and eval.metrics): MAE / RMSE in mm, iMAE / iRMSE in 1/km, iAbsRel unitless. A metric the
paper does not report for a row is absent from its ``metrics``.

A row's setting:

- ``dataset``: the test set (``void``, ``nyuv2``, ``tartanair``); ``points``: the sparse density (VOID's 150 / 500 /
  1500; TartanAir's and the VINS rows' tracker cap); ``sparsifier``: where the sparse depth came from (``void``: the
  points the VOID release ships, tracked by XIVO; ``vins``: a VINS-Mono front end on ground truth; ``unstated``: the
  paper does not say, e.g. NYUv2);
- ``depth_model``: the monocular model, one of DEPTH_MODELS ("" for depth completion methods, which use none);
- ``method``: ``GA only``, ``GA+SML`` or another method (KBNet, VOICED-S, ...); ``training_set``: what the SML (or the
  other method) was trained on (empty for GA only, which has no training);
- ``sml_inputs`` / ``regress``: the SML's input channels and regressed quantities (the paper's ablation table);
- ``samples``: how many test images were averaged, when the paper says.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from visynth.base.errors import InputError

PAPER = "Wofk et al., Monocular Visual-Inertial Depth Estimation, ICRA 2023"

# Canonical monocular model names, as the paper prints them.
DEPTH_MODELS = (
    "DPT-BEiT-Large",
    "DPT-SwinV2-Large",
    "DPT-Large",
    "DPT-Hybrid",
    "DPT-SwinV2-Tiny",
    "DPT-LeViT",
    "MiDaS-small",
    "MiDaS v2.0",
)
# What a user may type for each (`--depth-model`), lower case, without punctuation differences.
_ALIASES = {
    "dpt_beit_large_512": "DPT-BEiT-Large",
    "dpt-beit-large": "DPT-BEiT-Large",
    "dpt_beit_large": "DPT-BEiT-Large",
    "dpt_swin2_large_384": "DPT-SwinV2-Large",
    "dpt-swinv2-large": "DPT-SwinV2-Large",
    "dpt_large": "DPT-Large",
    "dpt-large": "DPT-Large",
    "dpt_hybrid": "DPT-Hybrid",
    "dpt-hybrid": "DPT-Hybrid",
    "dpt-h": "DPT-Hybrid",
    "dpt_swin2_tiny_256": "DPT-SwinV2-Tiny",
    "dpt-swinv2-tiny": "DPT-SwinV2-Tiny",
    "dpt_levit_224": "DPT-LeViT",
    "dpt-levit": "DPT-LeViT",
    "midas_small": "MiDaS-small",
    "midas-small": "MiDaS-small",
    "midas_v21_small": "MiDaS-small",
    "midas_v2": "MiDaS v2.0",
    "midas-v2.0": "MiDaS v2.0",
    "midas v2.0": "MiDaS v2.0",
}
NO_DEPTH_MODEL = ""  # depth completion methods (KBNet, VOICED, NLSPN) use no monocular model
DEFAULT_INPUTS = ("ga_depth", "scaffolding")
SCALE = ("scale",)


def canonical_depth_model(name: str) -> str:
    """'dpt_hybrid', 'DPT-Hybrid', 'midas_small' ... -> the paper's name; InputError for an unknown one."""
    text = str(name).strip()
    if text in DEPTH_MODELS:
        return text
    key = text.lower()
    if key in _ALIASES:
        return _ALIASES[key]
    for model in DEPTH_MODELS:
        if model.lower() == key:
            return model
    raise InputError(
        f"unknown depth model {name!r} for the paper's reference numbers; choices: {', '.join(DEPTH_MODELS)} "
        f"(or {', '.join(sorted(k for k in _ALIASES if '_' in k))})"
    )


@dataclass(frozen=True)
class ReferenceRow:
    table: str  # the paper's table label
    dataset: str
    points: int
    sparsifier: str
    depth_model: str
    method: str
    training_set: str
    metrics: dict[str, float]
    samples: int | None = None
    sml_inputs: tuple[str, ...] = DEFAULT_INPUTS
    regress: tuple[str, ...] = SCALE
    note: str = ""

    def __post_init__(self) -> None:
        if self.depth_model not in DEPTH_MODELS + (NO_DEPTH_MODEL,):
            raise ValueError(f"reference row: unknown depth model {self.depth_model!r}")
        if not self.metrics:
            raise ValueError("reference row without metrics")

    @property
    def is_ga_only(self) -> bool:
        return self.method == "GA only"

    def setting(self) -> str:
        """A one-line description of everything the numbers depend on."""
        parts = [
            f"{self.dataset} test",
            f"{self.points} pts ({self.sparsifier})",
            self.depth_model or "depth completion (no monocular model)",
        ]
        if self.training_set:
            parts.append(f"trained on {self.training_set}")
        if self.method == "GA+SML" and (self.sml_inputs != DEFAULT_INPUTS or self.regress != SCALE):
            parts.append(f"SML inputs {'+'.join(self.sml_inputs)}, regresses {'+'.join(self.regress)}")
        if self.samples:
            parts.append(f"{self.samples} images")
        if self.note:
            parts.append(self.note)
        return "; ".join(parts)

    def source(self) -> str:
        return f"paper {self.table}"


def _m(mae=None, rmse=None, imae=None, irmse=None, iabsrel=None) -> dict[str, float]:
    values = {"mae": mae, "rmse": rmse, "imae": imae, "irmse": irmse, "iabsrel": iabsrel}
    return {k: float(v) for k, v in values.items() if v is not None}


_rows: list[ReferenceRow] = []


def _add(**kwargs) -> None:
    _rows.append(ReferenceRow(**kwargs))


# Table "Evaluation on TartanAir" (tab:tartanair_eval): 690 test samples, VINS-Mono sparsifier on ground truth.
for _model, _ga, _sml in (
    ("DPT-Hybrid", (22.94, 35.49, 0.126), (16.11, 29.48, 0.093)),
    ("MiDaS v2.0", (58.11, 79.34, 0.299), (28.79, 46.67, 0.156)),
):
    _add(
        table="Table I (tab:tartanair_eval)",
        dataset="tartanair",
        points=150,
        sparsifier="vins",
        depth_model=_model,
        method="GA only",
        training_set="",
        metrics=_m(imae=_ga[0], irmse=_ga[1], iabsrel=_ga[2]),
        samples=690,
    )
    _add(
        table="Table I (tab:tartanair_eval)",
        dataset="tartanair",
        points=150,
        sparsifier="vins",
        depth_model=_model,
        method="GA+SML",
        training_set="TartanAir",
        metrics=_m(imae=_sml[0], irmse=_sml[1], iabsrel=_sml[2]),
        samples=690,
    )

# Table "Evaluation on VOID" (tab:void_eval): DPT-Hybrid, VOID 150 (the release's XIVO points), 800 test images.
_VOID_EVAL = "Table II (tab:void_eval)"
_add(
    table=_VOID_EVAL,
    dataset="void",
    points=150,
    sparsifier="void",
    depth_model="DPT-Hybrid",
    method="GA only",
    training_set="",
    metrics=_m(165.33, 243.11, 75.74, 106.37, 0.103),
    samples=800,
)
for _train, _vals in (
    ("VOID", (97.03, 167.82, 46.62, 74.67, 0.063)),
    ("TartanAir (zero-shot)", (98.49, 175.04, 45.55, 74.28, 0.062)),
    ("TartanAir + VOID", (82.65, 153.51, 38.56, 66.23, 0.051)),
):
    _add(
        table=_VOID_EVAL,
        dataset="void",
        points=150,
        sparsifier="void",
        depth_model="DPT-Hybrid",
        method="GA+SML",
        training_set=_train,
        metrics=_m(*_vals),
        samples=800,
    )

# Appendix table "More comprehensive comparison on VOID" (tab:appendix_void_comparison; its 150/500 DPT-BEiT-Large,
# DPT-Hybrid and MiDaS-small rows are the main paper's tab:void_comparison). All trained directly on VOID.
_COMPARISON = "appendix Table (tab:appendix_void_comparison)"
_OTHERS = {
    150: (
        ("VOICED-P", (179.66, 281.09, 95.27, 151.66)),
        ("VOICED-S", (174.04, 253.14, 87.39, 126.30)),
        ("KBNet", (131.54, 263.54, 66.84, 128.29)),
    ),
    500: (
        ("VOICED-P", (124.11, 217.43, 66.95, 121.23)),
        ("VOICED-S", (118.01, 195.32, 59.29, 101.72)),
        ("KBNet", (77.70, 172.49, 38.87, 85.59)),
    ),
    1500: (
        ("VOICED-P", (85.05, 169.79, 48.92, 104.02)),
        ("VOICED-S", (73.14, 146.40, 42.55, 93.16)),
        ("KBNet", (39.80, 95.86, 21.16, 49.72)),
    ),
}
_SML_BY_MODEL = {
    150: {
        "DPT-BEiT-Large": (76.95, 142.85, 34.25, 57.13),
        "DPT-SwinV2-Large": (81.79, 148.74, 37.65, 61.11),
        "DPT-Large": (92.44, 163.97, 43.95, 71.04),
        "DPT-Hybrid": (97.03, 167.82, 46.62, 74.67),
        "DPT-SwinV2-Tiny": (100.25, 174.16, 47.15, 75.10),
        "DPT-LeViT": (107.84, 187.84, 49.80, 79.96),
        "MiDaS-small": (113.27, 193.38, 53.86, 84.82),
    },
    500: {
        "DPT-BEiT-Large": (66.14, 126.44, 28.92, 49.85),
        "DPT-SwinV2-Large": (72.19, 133.29, 32.67, 54.49),
        "DPT-Large": (80.33, 143.77, 37.75, 61.53),
        "DPT-Hybrid": (81.30, 146.16, 37.35, 60.92),
        "DPT-SwinV2-Tiny": (86.11, 153.83, 39.47, 63.83),
        "DPT-LeViT": (91.02, 158.52, 41.28, 66.75),
        "MiDaS-small": (94.81, 164.36, 43.19, 69.25),
    },
    1500: {
        "DPT-BEiT-Large": (53.28, 105.56, 22.87, 40.56),
        "DPT-SwinV2-Large": (59.90, 110.94, 26.90, 44.02),
        "DPT-Large": (64.89, 116.72, 31.02, 49.98),
        "DPT-Hybrid": (69.03, 123.62, 31.91, 51.44),
        "DPT-SwinV2-Tiny": (72.61, 126.95, 33.98, 53.66),
        "DPT-LeViT": (71.62, 126.47, 33.42, 53.22),
        "MiDaS-small": (77.89, 135.27, 36.70, 57.55),
    },
}
for _points, _by_model in _SML_BY_MODEL.items():
    for _model, _vals in _by_model.items():
        if _points == 150 and _model == "DPT-Hybrid":
            continue  # the same numbers as Table II's "trained on VOID" row, listed once
        _add(
            table=_COMPARISON,
            dataset="void",
            points=_points,
            sparsifier="void",
            depth_model=_model,
            method="GA+SML",
            training_set="VOID",
            metrics=_m(*_vals),
        )
    for _method, _vals in _OTHERS[_points]:
        _add(
            table=_COMPARISON,
            dataset="void",
            points=_points,
            sparsifier="void",
            depth_model=NO_DEPTH_MODEL,
            method=_method,
            training_set="VOID",
            metrics=_m(*_vals),
        )

# Table "Testing zero-shot generalizability on NYUv2 and VOID" (tab:nyu_and_void): DPT-Hybrid, iMAE / iRMSE only.
_NYU_VOID = "Table IV (tab:nyu_and_void)"
for _points, _to_void, _to_nyu in (
    (150, (("NLSPN", 143.0, 238.1), ("GA+SML", 55.9, 85.2)), (("KBNet", 35.2, 67.8), ("GA+SML", 30.2, 48.9))),
    (500, (("NLSPN", 87.9, 174.7), ("GA+SML", 43.9, 69.5)), (("KBNet", 28.0, 57.2), ("GA+SML", 26.8, 44.5))),
):
    for _rows_of, _dataset, _sparsifier, _train in (
        (_to_void, "void", "void", "NYUv2 (zero-shot)"),
        (_to_nyu, "nyuv2", "unstated", "VOID (zero-shot)"),
    ):
        for _method, _imae, _irmse in _rows_of:
            _add(
                table=_NYU_VOID,
                dataset=_dataset,
                points=_points,
                sparsifier=_sparsifier,
                depth_model="DPT-Hybrid" if _method == "GA+SML" else NO_DEPTH_MODEL,
                method=_method,
                training_set=_train,
                metrics=_m(imae=_imae, irmse=_irmse),
            )

# Appendix table "low densities" (tab:vis_void_low_vins): DPT-Hybrid, SML trained directly on VOID.
_LOW = "appendix Table (tab:vis_void_low_vins)"
for _sparsifier, _points, _samples, _note, _ga, _sml in (
    (
        "void",
        150,
        792,
        "excluding first-in-sequence frames",
        (164.98, 242.38, 75.91, 106.65, 0.103),
        (96.78, 167.35, 46.73, 74.87, 0.062),
    ),
    (
        "vins",
        150,
        800,
        "VINS-Mono front end, <= 150 features (~104 per frame)",
        (167.11, 248.68, 76.64, 108.18, 0.104),
        (138.42, 223.08, 67.39, 98.96, 0.092),
    ),
    (
        "vins",
        50,
        800,
        "VINS-Mono front end, <= 50 features (~44 per frame)",
        (180.29, 264.95, 81.94, 114.72, 0.111),
        (148.65, 236.71, 70.23, 103.93, 0.095),
    ),
):
    _add(
        table=_LOW,
        dataset="void",
        points=_points,
        sparsifier=_sparsifier,
        depth_model="DPT-Hybrid",
        method="GA only",
        training_set="",
        metrics=_m(*_ga),
        samples=_samples,
        note=_note,
    )
    _add(
        table=_LOW,
        dataset="void",
        points=_points,
        sparsifier=_sparsifier,
        depth_model="DPT-Hybrid",
        method="GA+SML",
        training_set="VOID",
        metrics=_m(*_sml),
        samples=_samples,
        note=_note,
    )

# Table "Experiments with input and regressed modalities in SML" (tab:ablations): DPT-Hybrid, SML trained on
# TartanAir, tested on TartanAir and zero-shot on VOID 150. The GA-only baseline equals Tables I and II.
_ABLATION = "Table VI (tab:ablations)"
for _inputs, _regress, _ta, _void in (
    (("ga_depth",), SCALE, (22.63, 35.30, 0.125), (111.55, 159.83, 0.212)),
    (("ga_depth", "confidence"), SCALE, (22.51, 35.09, 0.124), (122.77, 179.09, 0.238)),
    (("ga_depth", "scaffolding", "confidence"), SCALE, (16.90, 30.63, 0.094), (63.55, 94.78, 0.092)),
    (("ga_depth", "scaffolding", "confidence", "gradients"), SCALE, (17.07, 30.14, 0.098), (50.19, 79.88, 0.069)),
    (("ga_depth", "scaffolding", "confidence", "grayscale"), SCALE, (16.87, 30.15, 0.096), (57.25, 87.83, 0.083)),
    (("ga_depth", "scaffolding", "confidence", "rgb"), SCALE, (18.03, 31.64, 0.102), (59.08, 91.00, 0.080)),
    (DEFAULT_INPUTS, ("shift",), (17.03, 30.12, 0.096), (62.34, 90.91, 0.086)),
    (DEFAULT_INPUTS, ("scale", "shift"), (16.28, 29.53, 0.092), (50.95, 80.96, 0.071)),
):
    _add(
        table=_ABLATION,
        dataset="tartanair",
        points=150,
        sparsifier="vins",
        depth_model="DPT-Hybrid",
        method="GA+SML",
        training_set="TartanAir",
        metrics=_m(imae=_ta[0], irmse=_ta[1], iabsrel=_ta[2]),
        sml_inputs=_inputs,
        regress=_regress,
    )
    _add(
        table=_ABLATION,
        dataset="void",
        points=150,
        sparsifier="void",
        depth_model="DPT-Hybrid",
        method="GA+SML",
        training_set="TartanAir (zero-shot)",
        metrics=_m(imae=_void[0], irmse=_void[1], iabsrel=_void[2]),
        sml_inputs=_inputs,
        regress=_regress,
    )

REFERENCE_ROWS: tuple[ReferenceRow, ...] = tuple(_rows)


@dataclass(frozen=True)
class Setting:
    """What one of our runs was: the fields a reference row must share to be shown beside it."""

    dataset: str
    points: int | None
    sparsifier: str
    depth_model: str | None  # None: a stand-in or an unknown model, so no paper row matches
    sml_inputs: tuple[str, ...] = DEFAULT_INPUTS
    regress: tuple[str, ...] = SCALE
    with_sml: bool = True
    why_no_match: str = field(default="", compare=False)


def matching_rows(setting: Setting) -> list[ReferenceRow]:
    """The paper's rows measured in this setting: same test set, density, sparsifier and depth model; GA+SML rows
    also need the same SML inputs and regressed quantities. Depth completion rows (KBNet, ...) of the same test set,
    density and sparsifier come along when the run has an SML, as the paper lists them beside GA+SML."""
    if setting.depth_model is None or setting.points is None:
        return []
    rows = []
    for row in REFERENCE_ROWS:
        if (row.dataset, row.points, row.sparsifier) != (setting.dataset, setting.points, setting.sparsifier):
            continue
        if row.depth_model not in (setting.depth_model, NO_DEPTH_MODEL):
            continue
        if row.method == "GA+SML" and (
            not setting.with_sml or (row.sml_inputs, row.regress) != (setting.sml_inputs, setting.regress)
        ):
            continue
        if row.method not in ("GA only", "GA+SML") and not setting.with_sml:
            continue
        rows.append(row)
    return rows


# Runtime table (tab:performance_tx2 / tab:appendix_performance): ms per stage, 150 sparse points, MAX-N mode.
RUNTIME_STAGES = ("depth_inference", "d2h_copy", "global_alignment", "scaffolding", "h2d_copy", "sml_inference")


@dataclass(frozen=True)
class RuntimeColumn:
    platform: str
    depth_model: str
    resolution: str
    stages_ms: dict[str, float]
    total_ms: float


def _rt(platform, model, resolution, values, total) -> RuntimeColumn:
    return RuntimeColumn(platform, model, resolution, dict(zip(RUNTIME_STAGES, map(float, values))), float(total))


RUNTIME_REFERENCE: tuple[RuntimeColumn, ...] = (
    _rt("Jetson AGX Orin", "DPT-BEiT-L", "384x384", (144.8, 12.8, 2.6, 12.2, 3.3, 2.2), 177.9),
    _rt("Jetson AGX Orin", "DPT-SwinV2-L", "384x384", (70.0, 123.7, 2.8, 13.8, 3.6, 2.4), 216.4),
    _rt("Jetson AGX Orin", "DPT-L", "384x384", (38.7, 56.4, 2.8, 12.7, 3.5, 2.2), 116.2),
    _rt("Jetson AGX Orin", "DPT-H", "384x384", (53.9, 18.4, 2.5, 12.1, 3.3, 2.2), 92.5),
    _rt("Jetson AGX Orin", "DPT-SwinV2-T", "256x256", (36.2, 3.8, 1.3, 6.6, 2.3, 1.7), 51.9),
    _rt("Jetson AGX Orin", "DPT-LeViT", "224x224", (31.4, 0.2, 1.1, 5.4, 2.2, 1.9), 42.2),
    _rt("Jetson AGX Orin", "MiDaS-s", "256x256", (29.2, 0.6, 1.3, 6.7, 2.4, 1.7), 41.9),
    _rt("Jetson AGX Orin", "MiDaS-s-TRT", "256x256", (1.5, 5.2, 1.3, 6.6, 2.2, 1.7), 18.5),
    _rt("Jetson TX2", "MiDaS-s-TRT", "256x256", (5.1, 24.9, 3.7, 49.1, 4.2, 5.4), 92.2),
)
RUNTIME_TABLE = "Table V (tab:performance_tx2) / appendix (tab:appendix_performance); SML runs in TensorRT"
