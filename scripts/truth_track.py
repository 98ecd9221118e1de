#!/usr/bin/env python3
"""Writes a facetrack-style track.jsonl from a facesynth video's ground-truth sidecars (pose,
camera focal, expression, identity of every frame): the oracle track that isolates the depth
reconstruction from tracking errors in the depth benchmark (scripts/bench-depth.sh).
  python3 scripts/truth_track.py data/videos/depth-video-1 out/truth-track/depth-video-1
"""
import json, math, os, sys, glob

def log_so3(r):
    c = max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0))
    a = math.acos(c)
    if a < 1e-9:
        return [0.0, 0.0, 0.0]
    s = 2.0 * math.sin(a)
    return [a * (r[2][1] - r[1][2]) / s, a * (r[0][2] - r[2][0]) / s, a * (r[1][0] - r[0][1]) / s]

video, out = sys.argv[1], sys.argv[2]
os.makedirs(out, exist_ok=True)
lines = []
for i, path in enumerate(sorted(glob.glob(os.path.join(video, "frame_*.json")))):
    g = json.load(open(path))
    p = g["params"]
    lines.append(json.dumps({
        "frame": i, "name": os.path.splitext(os.path.basename(path))[0], "status": "tracked",
        "blurry": False, "blur": 0.0, "bbox": g["bbox"], "rotation": log_so3(p["rotation"]),
        "euler_deg": [g["pose"]["yaw"], g["pose"]["pitch"], g["pose"]["roll"]],
        "translation": p["translation"], "focal": g["camera"]["focal"][0],
        "expression": p["expression"], "identity_version": 1, "identity": p["identity"],
        "fit_residual_px": 0.0, "failure_score": 0.0,
        "timings": {"blur_ms": 0, "face_detect_ms": 0, "landmarks_ms": 0, "fit_ms": 0, "adapt_ms": 0, "total_ms": 0},
        "error": None}))
tmp = os.path.join(out, ".track.jsonl.tmp")
with open(tmp, "w") as f:
    f.write("\n".join(lines) + "\n")
os.replace(tmp, os.path.join(out, "track.jsonl"))
