"""The report's figures (matplotlib, no pyplot state): each function returns a Figure."""

from __future__ import annotations

import numpy as np

PHASES = ("first", "repeated")
COLORS = {"predicted": "#c0392b", "captured": "#2c7fb8", "catch": "#f39c12", "first": "#444444",
          "repeated": "#8e44ad"}
#: Conditions' colours, in the key's order: the predicted red first, then colour-blind-safe ones
#: (Okabe & Ito 2008; Tol 2021) away from the blue of the captured time and the orange of the
#: catch intervals.
CONDITION_COLORS = ("#c0392b", "#009e73", "#cc79a7", "#999933", "#882255", "#332288")


def condition_colors(conditions) -> dict[str, str]:
    """condition -> its colour (the key's order; one condition is drawn in the predicted red)."""
    conditions = list(conditions)
    if len(conditions) <= 1:
        return {c: COLORS["predicted"] for c in conditions}
    return {c: CONDITION_COLORS[k % len(CONDITION_COLORS)] for k, c in enumerate(conditions)}


def _figure(w: float, h: float, layout: str | None = "constrained"):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout=layout)


def paired_points(participants):
    """Per phase, each participant's ambiguity and detection rate joined by a line."""
    fig = _figure(7, 3.4)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, phase in zip(axes, PHASES, strict=True):
        t = participants[participants["phase"] == phase]
        for _, r in t.iterrows():
            ax.plot([0, 1], [r["ambiguity"], r["detection"]], color="0.6", lw=0.8, marker="o", ms=3, alpha=0.7)
        if len(t):
            ax.plot([0, 1], [t["ambiguity"].mean(), t["detection"].mean()], color="k", lw=2.5, marker="s", ms=6,
                    label="mean")
        ax.set_xticks([0, 1], ["captured time\n(ambiguity, eq. 8)", "predicted intervals\n(detection, eq. 7)"])
        ax.set_xlim(-0.3, 1.3)
        ax.set_title(f"{phase} viewing (n = {len(t)})")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("fraction of time marked unnatural")
    axes[0].legend(loc="upper left", frameon=False)
    return fig


def distributions(participants):
    """Strip plot with box of detection, ambiguity and their difference, per phase."""
    fig = _figure(7, 3.4)
    ax = fig.subplots()
    rng = np.random.default_rng(0)  # jitter only
    labels, pos = [], 0
    for phase in PHASES:
        t = participants[participants["phase"] == phase]
        for col, color in (("ambiguity", COLORS["captured"]), ("detection", COLORS["predicted"]),
                           ("difference", "0.3")):
            v = t[col].dropna().to_numpy()
            if len(v):
                ax.boxplot([v], positions=[pos], widths=0.5, showfliers=False,
                           medianprops={"color": "k"}, boxprops={"color": "0.5"})
                ax.scatter(pos + rng.uniform(-0.15, 0.15, len(v)), v, s=10, color=color, alpha=0.7, zorder=3)
            labels.append(f"{col}\n{phase}")
            pos += 1
        pos += 0.5
    ticks = [k + 0.5 * (k // 3) for k in range(len(labels))]
    ax.set_xticks(ticks, labels, fontsize=8)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_ylabel("per participant")
    ax.grid(axis="y", alpha=0.3)
    return fig


def timeline(entries, marks, participants: list[str], conditions=()):
    """One item: per version and phase a band (top to bottom) with the predicted intervals
    coloured by condition (``conditions``: the key's, in order; their colours in the legend), the
    catch intervals (orange) and in a dialogue the other party's turns (grey), and every
    participant's marks as a raster row. One Axes for all bands: a report draws one of these per clip."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Patch

    colours = condition_colors(conditions or sorted({iv.condition for e in entries for iv in e.predicted}))

    rows = [(e, phase) for e in entries for phase in PHASES]
    height = 1.1 + 0.9 * len(rows)
    fig = _figure(8, height, layout=None)  # a fixed layout: many of these are drawn
    fig.subplots_adjust(left=0.1, right=0.98, top=1 - 0.55 / height, bottom=0.5 / height)
    ax = fig.subplots()
    marks = marks[marks["stimulus"].isin({e.id for e in entries})]
    by = dict(tuple(marks.groupby(["stimulus", "phase"], sort=False)))
    spans = {"other": [], "catch": []} | {("predicted", c): [] for c in colours}
    duration = max(e.duration_s for e in entries)
    for k, (e, phase) in enumerate(rows):
        top = len(rows) - k  # band k is [top - 1, top), the first at the top
        box = (top - 0.96, top - 0.04)

        def span(kind, a, b, box=box):
            spans[kind].append([(a, box[0]), (b, box[0]), (b, box[1]), (a, box[1])])

        for seg in e.raw.get("segments", []):  # a dialogue: the other party's turns (the avatar listens)
            if seg.get("speaker") == "other":
                span("other", seg["start_s"], seg["end_s"])
        for iv in e.predicted:
            span(("predicted", iv.condition if iv.condition in colours else next(iter(colours))), iv.start_s,
                 iv.end_s)
        for iv in e.catch:
            span("catch", iv.start_s, iv.end_s)
        m = by.get((e.id, phase))
        if m is not None and len(m):  # a raster row per participant who marked
            present = set(m["participant"])
            row = {pid: j for j, pid in enumerate(p for p in participants if p in present)}
            y = box[1] - (box[1] - box[0]) * (m["participant"].map(row).to_numpy() + 0.5) / len(row)
            segs = np.stack([np.column_stack([m["start_s"], y]), np.column_stack([m["end_s"], y])], axis=1)
            ax.add_collection(LineCollection(segs, colors=COLORS[phase],
                                             linewidths=max(0.5, min(6.0, 60 / len(row)))))
    layers = [("other", "0.85", 0.6), *((("predicted", c), col, 0.3) for c, col in colours.items()),
              ("catch", COLORS["catch"], 0.3)]
    for kind, color, alpha in layers:
        if spans[kind]:
            ax.add_collection(PolyCollection(spans[kind], facecolors=color, alpha=alpha, linewidths=0, zorder=0))
    ax.hlines(range(1, len(rows)), 0, duration, color="0.6", lw=0.8)
    ax.set_xlim(0, duration)
    ax.set_ylim(0, len(rows))
    ax.set_yticks([len(rows) - k - 0.5 for k in range(len(rows))],
                  [f"v{e.version}\n{phase}" for e, phase in rows], fontsize=8)
    ax.tick_params(axis="y", length=0)
    other = any(seg.get("speaker") == "other" for e in entries for seg in e.raw.get("segments", []))
    shown = [c for c in colours if spans[("predicted", c)]]
    handles = [Patch(facecolor=colours[c], alpha=0.5, label=f"predicted: {c}") for c in shown]
    handles.append(Patch(facecolor=COLORS["catch"], alpha=0.5, label="catch"))
    if other:
        handles.append(Patch(facecolor="0.85", label="other speaker"))
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(handles), fontsize=7,
              frameon=False)
    ax.set_title(f"{entries[0].clip} ({entries[0].item}); a row per participant", fontsize=10, pad=16)
    ax.set_xlabel("time in clip (s)")
    return fig


def lag_sweep(sweep, chosen: float):
    fig = _figure(7, 3)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, phase in zip(axes, PHASES, strict=True):
        t = sweep[sweep["phase"] == phase]
        ax.plot(t["lag_s"], t["detection"], marker="o", color=COLORS["predicted"], label="detection")
        ax.plot(t["lag_s"], t["ambiguity"], marker="o", color=COLORS["captured"], label="ambiguity")
        ax.axvline(chosen, color="0.5", ls="--", lw=1)
        ax.set_title(f"{phase} viewing")
        ax.set_xlabel("reaction lag (s): marks moved earlier by")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean over participants")
    axes[0].legend(frameon=False)
    return fig


def sdt_summary(participants):
    """d' and criterion c per participant and phase (segment signal detection)."""
    fig = _figure(7, 3)
    axes = fig.subplots(1, 2)
    rng = np.random.default_rng(1)
    for ax, col in zip(axes, ("dprime", "criterion"), strict=True):
        for k, phase in enumerate(PHASES):
            v = participants.loc[participants["phase"] == phase, col].dropna().to_numpy()
            ax.scatter(k + rng.uniform(-0.12, 0.12, len(v)), v, s=12, color=COLORS[phase], alpha=0.7)
            if len(v):
                ax.hlines(v.mean(), k - 0.25, k + 0.25, color="k", lw=2)
        ax.set_xticks([0, 1], PHASES)
        ax.axhline(0, color="0.7", lw=0.8)
        ax.set_title("d'" if col == "dprime" else "criterion c")
        ax.grid(axis="y", alpha=0.3)
    return fig


def latencies(scores, lag: float):
    """Onset latency of hits (mark onset minus interval start), per phase, with the chosen lag."""
    fig = _figure(7, 2.8)
    ax = fig.subplots()
    t = scores[scores["excluded"] == ""]
    for phase in PHASES:
        v = [x for row in t.loc[t["phase"] == phase, "latencies_s"] for x in row]
        if v:
            ax.hist(v, bins=np.arange(0, max(v) + 0.1, 0.1), alpha=0.5, color=COLORS[phase],
                    label=f"{phase} (median {np.median(v):.2f} s)")
    ax.axvline(lag, color="0.3", ls="--", lw=1, label=f"reaction lag used ({lag:g} s)")
    ax.set_xlabel("mark onset after the predicted interval's start (s)")
    ax.set_ylabel("hits")
    ax.legend(frameon=False)
    return fig


def catch_rates(catches, threshold: float | None):
    fig = _figure(7, 2.8)
    ax = fig.subplots()
    if catches.empty:
        ax.text(0.5, 0.5, "no catch intervals in this study", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    rate = catches.groupby("participant")["hit"].mean()
    ax.bar(range(len(rate)), rate.to_numpy(), color=COLORS["catch"])
    ax.set_xticks(range(len(rate)), rate.index, rotation=90, fontsize=6 if len(rate) > 40 else 8)
    if threshold is not None:
        ax.axhline(threshold, color="k", ls="--", lw=1, label=f"inclusion threshold {threshold:g}")
        ax.legend(frameon=False)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("catch intervals marked")
    return fig


def power_curve(curve, margin: float, target: float):
    fig = _figure(7, 2.8)
    ax = fig.subplots()
    ax.plot(curve["n"], curve["power"], marker="o", label="simulated")
    ax.plot(curve["n"], curve["analytic"], marker="s", ls="--", label="analytic (bound)")
    ax.axhline(target, color="0.5", lw=1)
    ax.set_xlabel("participants")
    ax.set_ylabel(f"power of TOST (margin {margin:g})")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(frameon=False)
    return fig


def conditions(summary):
    """Detection per condition (mean over participants, 95% CI) in both viewings, the mean
    ambiguity as a dashed line per viewing (rows of :func:`analysis.stats.condition_summary`)."""
    fig = _figure(7, 3.4)
    ax = fig.subplots()
    names = list(dict.fromkeys(summary["condition"]))
    x = np.arange(len(names))
    for k, phase in enumerate(PHASES):
        t = summary[summary["phase"] == phase].set_index("condition").reindex(names)
        if t["detection"].isna().all():
            continue
        off = (k - 0.5) * 0.3
        err = np.vstack([t["detection"] - t["ci_low"], t["ci_high"] - t["detection"]])
        ax.errorbar(x + off, t["detection"], yerr=err, fmt="o", ms=6, capsize=4, color=COLORS[phase],
                    label=f"detection, {phase} viewing")
        ax.axhline(t["ambiguity"].mean(), color=COLORS[phase], ls="--", lw=1, label=f"ambiguity, {phase} viewing")
    ax.set_xticks(x, names)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction marked unnatural")
    ax.set_xlabel("condition")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(frameon=False, fontsize=8, loc="upper left")
    return fig


def summary(rows, margin: float):
    """The report's first figure: per viewing, the ambiguity (captured time) and each condition's
    detection, mean over participants with its 95% CI (rows: type, phase, mean, ci_low, ci_high;
    type "captured" or a condition), and each condition's difference from the ambiguity against
    the equivalence margin (rows' diff, diff_low, diff_high: the 90% CI of the TOST)."""
    fig = _figure(8, 4.2)
    left, right = fig.subplots(1, 2, width_ratios=[3, 2])
    types = list(dict.fromkeys(rows["type"]))
    conditions = [t for t in types if t != "captured"]
    colours = {"captured": COLORS["captured"]} | condition_colors(conditions)
    x = np.arange(len(PHASES))
    width = 0.8 / max(len(types), 1)
    for k, typ in enumerate(types):
        t = rows[rows["type"] == typ].set_index("phase").reindex(list(PHASES))
        off = (k - (len(types) - 1) / 2) * width
        err = np.vstack([t["mean"] - t["ci_low"], t["ci_high"] - t["mean"]])
        label = "captured time (ambiguity)" if typ == "captured" else f"{typ} (detection)"
        left.errorbar(x + off, t["mean"], yerr=err, fmt="o", ms=6, capsize=4, color=colours[typ], label=label)
        if typ != "captured":
            right.errorbar(x + off, t["diff"], yerr=np.vstack([t["diff"] - t["diff_low"], t["diff_high"] - t["diff"]]),
                           fmt="s", ms=5, capsize=4, color=colours[typ], label=typ)
    left.set_xticks(x, [f"{p} viewing" for p in PHASES])
    left.set_ylim(0, 1)
    left.set_ylabel("fraction marked unnatural (95% CI)")
    left.grid(axis="y", alpha=0.3)
    below = {"frameon": False, "fontsize": 8, "loc": "upper center", "bbox_to_anchor": (0.5, -0.1), "ncol": 2}
    left.legend(**below)  # below the axes: inside, a legend can hide a CI
    right.axhspan(-margin, margin, color="0.85", alpha=0.6, lw=0, label=f"equivalence margin ±{margin:g}")
    right.axhline(0, color="0.5", lw=0.8)
    right.set_xticks(x, [f"{p} viewing" for p in PHASES])
    right.set_ylabel("detection − ambiguity (90% CI)")
    right.grid(axis="y", alpha=0.3)
    right.legend(**below)
    return fig


def item_rates(items, conditions):
    """Per item and viewing: the ambiguity and each condition's detection, pooled over the
    participants who saw it (rows of :func:`analysis.scoring.table.item_rates`)."""
    names = list(dict.fromkeys(items["item"]))
    fig = _figure(max(7.0, 0.22 * len(names) + 2), 5.2)
    axes = fig.subplots(2, 1, sharex=True)
    colours = {"captured": COLORS["captured"]} | condition_colors(conditions)
    x = {n: k for k, n in enumerate(names)}
    types = ["captured", *[c for c in conditions if c in set(items["type"])]]
    for ax, phase in zip(axes, PHASES, strict=True):
        t = items[items["phase"] == phase]
        for j, typ in enumerate(types):
            u = t[t["type"] == typ]
            off = (j - (len(types) - 1) / 2) * 0.15
            ax.scatter(u["item"].map(x) + off, u["rate"], s=14, color=colours.get(typ, "0.3"),
                       label="captured time (ambiguity)" if typ == "captured" else typ)
        ax.set_ylim(0, 1)
        ax.set_ylabel(f"{phase} viewing")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(frameon=False, fontsize=8, ncol=len(types), loc="upper left")
    axes[1].set_xticks(range(len(names)), names, rotation=90, fontsize=7)
    axes[1].set_xlabel("item")
    return fig


def judged(res):
    """A judged test's main result with its 95% CIs, as its plugin asks
    (:class:`analysis.judged.paradigms._plugin.IntervalFigure`)."""
    from analysis.judged.paradigms import PLUGINS

    fig = _figure(6.4, 0.5 + 0.45 * max(len(res.conditions), 2))
    ax = fig.subplots()
    spec = PLUGINS[res.type].figure(res)
    if spec is None:
        ax.text(0.5, 0.5, "no answers to show", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    if spec.ref is not None:
        ax.axvline(spec.ref, color="0.6", lw=1, ls="--")
    if spec.xlim is not None:
        ax.set_xlim(*spec.xlim)
    ax.set_xlabel(spec.xlabel)
    y = np.arange(len(spec.labels))
    mid, lo, hi = (np.asarray(v, float) for v in (spec.mid, spec.lo, spec.hi))
    if spec.clip:  # an interval beyond the scale is drawn to its end
        lo, hi = np.clip(lo, *ax.get_xlim()), np.clip(hi, *ax.get_xlim())
    err = np.vstack([mid - np.where(np.isfinite(lo), lo, mid), np.where(np.isfinite(hi), hi, mid) - mid])
    ax.errorbar(mid, y, xerr=err, fmt="o", color="k", capsize=3)
    ax.set_yticks(y, spec.labels)
    ax.invert_yaxis()
    ax.set_title(res.title, fontsize=10)
    return fig
