"""Tables of reports/dense-synth/: faceeval track's tracks.json and dense_scores.json per video,
averaged over all videos and over the challenging subset (videos 1, 2 and 5)."""
import json, math, pathlib, sys

root = pathlib.Path(sys.argv[1])
videos = sorted(p for p in root.iterdir() if (p / "tracks.json").is_file())
# A hand over the face with glasses (1), over an eye with the head leaving (2), and video 5:
# large rotation, three hand passes, exaggerated expression (configs/track-video-*.toml).
challenging = {"track-video-1", "track-video-2", "track-video-5"}
keys = [("nme_mean", "landmark NME (%)", 100), ("mesh_error_mm", "mesh (mm)", 1), ("mesh_error", "mesh (% IPD)", 1),
        ("expression_change", "expression change", 1), ("jitter", "jitter (% IPD)", 1), ("lost_share", "lost (%)", 100)]


def rows(vs):
    by = {}
    for v in vs:
        scores = json.load(open(v / "dense_scores.json")) if (v / "dense_scores.json").is_file() else {}
        for m in json.load(open(v / "tracks.json"))["methods"]:
            m = dict(m)
            s = scores.get(m["method"], {})
            m["texture_error"] = s.get("texture_error")
            m["texture_error_affine"] = s.get("texture_error_affine")
            occ = s.get("occlusion") or {}
            m["occ_p"], m["occ_r"] = occ.get("hand_precision"), occ.get("hand_recall")
            by.setdefault(m["method"], []).append(m)
    return by


def mean(ms, k, s=1):
    vals = [m[k] for m in ms if m.get(k) is not None and not (isinstance(m[k], float) and math.isnan(m[k]))]
    return f"{s * sum(vals) / len(vals):.3f}" if vals else "-"


for title, vs in [("all videos", videos), ("challenging subset", [v for v in videos if v.name in challenging])]:
    if not vs:
        continue
    print(f"### {title} ({', '.join(v.name for v in vs)})\n")
    print("| method | " + " | ".join(k[1] for k in keys) + " | texture (grey levels) | texture after gain and bias fit | occlusion precision (hand frames) | occlusion recall (hand frames) |")
    print("|---|" + "---:|" * (len(keys) + 4))
    for method, ms in rows(vs).items():
        cells = [mean(ms, k, s) for k, _, s in keys] + [mean(ms, "texture_error"), mean(ms, "texture_error_affine"), mean(ms, "occ_p"), mean(ms, "occ_r")]
        print(f"| {method} | " + " | ".join(cells) + " |")
    print()
