"""A Foxglove layout for the run topics: the 3D scene, mode probabilities and wheel speeds.

:data:`LAYOUT_FILE` is the layout of the built-in scenarios' robot (three wheels, ``healthy``
and ``wheel j failed`` hypotheses), shipped with the package; :func:`foxglove_layout` builds it
for another robot (``omnifault run --mcap`` writes the run's own beside ``run.mcap``). Import
it in Foxglove with *Layouts > Import from file*.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omnifault.logs.records import slug
from omnifault.logs.schemas import BASE_FRAME, MAP_FRAME

LAYOUT_FILE = Path(__file__).with_name("foxglove_layout.json")

#: Hypotheses and wheel count of :data:`LAYOUT_FILE`.
DEFAULT_HYPOTHESES = ("healthy", "wheel 1 failed", "wheel 2 failed", "wheel 3 failed")
DEFAULT_WHEELS = 3


def probability_path(label: str) -> str:
    """Message path of one mode probability in ``/diagnostics`` (a number as a string, which
    Foxglove plots)."""
    return f'/diagnostics.status[0].values[:]{{key=="p_{slug(label)}"}}.value'


def foxglove_layout(
    hypotheses: Sequence[str] = DEFAULT_HYPOTHESES, n_wheels: int = DEFAULT_WHEELS
) -> dict[str, Any]:
    """The layout (a JSON-ready dict): a top-down 3D view of ``map`` (markers, plan, estimated
    and true pose, the ``base_link`` frame), the mode probabilities from ``/diagnostics``, the
    commanded and actual wheel speeds, and the detector's diagnostics."""
    import json

    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(
        title="map",
        config=fl.ThreeDeeConfig(
            follow_tf=MAP_FRAME,
            follow_mode="follow-none",
            camera_state=fl.ThreeDeeCameraState(perspective=False, distance=14.0,
                                                target_offset=(3.0, 2.0, 0.0)),  # fmt: skip
            layers={"grid": fl.BaseRendererGridLayerSettings(frame_id=MAP_FRAME, size=20,
                                                             divisions=20)},  # fmt: skip
            transforms={BASE_FRAME: fl.BaseRendererLayerSettingsTransform(visible=True)},
            topics={
                "/markers": fl.BaseRendererRosMarkerTopicSettings(visible=True),
                "/plan": fl.BaseRendererPosesTopicSettings(visible=True, type="line",
                                                           line_width=0.03),  # fmt: skip
                "/odom": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow",
                                                          color="#1f77b4", show_covariance=True),
                "/ground_truth/odom": fl.BaseRendererPoseTopicSettings(
                    visible=True, type="arrow", color="#2ca02c"),
            },
        ),
    )  # fmt: skip
    probabilities = fl.PlotPanel(
        title="mode probabilities",
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=probability_path(h), label=h, enabled=True)
                   for h in hypotheses],
            min_y_value=0.0, max_y_value=1.0, show_legend=True,
        ),
    )  # fmt: skip
    wheels = fl.PlotPanel(
        title="wheel speeds [rad/s]: command and state",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value=f"/wheels/{src}.velocity[{j}]", label=f"wheel {j + 1} {src}",
                              enabled=True, line_style="solid" if src == "command" else "dashed")
                for j in range(n_wheels) for src in ("command", "state")
            ],
            show_legend=True,
        ),
    )  # fmt: skip
    detector = fl.DiagnosticsDetailPanel(
        title="fault detector",
        config=fl.DiagnosticsDetailConfig(topic_to_render="/diagnostics",
                                          selected_hardware_id="omnifault"),  # fmt: skip
    )
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=probabilities), fl.SplitItem(content=wheels),
        fl.SplitItem(content=detector),
    ])  # fmt: skip
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=scene), fl.SplitItem(proportion=2, content=right),
    ]))  # fmt: skip
    out: dict[str, Any] = json.loads(layout.to_json())
    return out


def write_layout(path: str | Path, **kwargs: Any) -> Path:
    """Write :func:`foxglove_layout` as indented JSON to ``path``."""
    import json

    p = Path(path)
    p.write_text(json.dumps(foxglove_layout(**kwargs), indent=2) + "\n")
    return p
