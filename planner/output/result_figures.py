"""The figures and the view of one result, written into an output folder."""

from __future__ import annotations

from planner.output.out_dir import OutDir

__all__ = ["write_result_figures"]


def write_result_figures(doc: dict, od: OutDir) -> None:
    """Write a result's PNG figures, its joint plot (when timed) and its HTML view.

    Args:
        doc: The result as JSON data (:meth:`planner.results.PlanResult.to_json`).
        od: The output folder; every file is registered with it, so an
            interrupted write leaves only complete files.
    """
    from planner.output.figures import figure_names, write_figures
    from planner.output.joint_plot import write_joint_plot
    from planner.output.viewer import write_html

    for name in figure_names([r["name"] for r in doc["robots"]]):
        od.path(f"figures/{name}")
    for path in write_figures(doc, od.root / "figures"):
        od.wrote(path)
    if doc.get("cycle_time_s") is not None:
        od.wrote(write_joint_plot(doc, od.path("figures/joints.png")))
    od.wrote(write_html(doc, od.path("view.html")))
