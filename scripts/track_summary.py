"""Averages reports/track-synth/<video>/tracks.json over the videos into one Markdown table."""
import json, math, pathlib, sys

root = pathlib.Path(sys.argv[1])
videos = sorted(p for p in root.iterdir() if (p / "tracks.json").is_file())
keys = [("lost_share", "lost (%)", 100), ("nme_mean", "NME mean (%)", 100), ("failure_share", "failure > 8 % (%)", 100),
        ("jitter", "jitter (% IPD)", 1), ("motion_error", "motion error (% IPD)", 1),
        ("expression_change", "expression change", 1), ("mesh_error", "mesh (% IPD)", 1), ("mesh_error_mm", "mesh (mm)", 1),
        ("identity_mesh_mm", "identity (mm)", 1), ("mean_face_mesh_mm", "mean face (mm)", 1)]
by = {}
for v in videos:
    for m in json.load(open(v / "tracks.json"))["methods"]:
        by.setdefault(m["method"], []).append(m)
print(f"Mean over {len(videos)} videos ({', '.join(v.name for v in videos)}).\n")
print("| method | " + " | ".join(k[1] for k in keys) + " | worst recovery (frames) | worst re-acquisition (frames) |")
print("|---|" + "---:|" * (len(keys) + 2))
for method, ms in by.items():
    cells = []
    for k, _, s in keys:
        vals = [m[k] for m in ms if m[k] is not None and not (isinstance(m[k], float) and math.isnan(m[k]))]
        cells.append(f"{s * sum(vals) / len(vals):.3f}" if vals else "-")
    def worst(key):
        rec = [r for m in ms for r in m.get(key, [])]
        return "-" if not rec else ("never" if any(r is None for r in rec) else str(max(rec)))
    print(f"| {method} | " + " | ".join(cells) + f" | {worst('recovery_frames')} | {worst('reacquire_frames')} |")
print()
for v in videos:
    print(f"- {v.name}: [{v.name}/tracks.md]({v.name}/tracks.md)")
