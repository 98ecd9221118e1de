"""Train and test dlib's ERT shape predictor on the faces and boxes facecap exported.

Reads faces.csv (image, pts, key, part, x, y, width, height; 0-based boxes) written by
`facetrain predict`: part "other" trains, part "predicted" tests. Prints inter-pupil NME
(mean of points 36-41 and 42-47, as facecap), training time, time per face and model size for
dlib, beside facecap's NME on the same faces from its .pts predictions.
"""
import argparse
import csv
import os
import re
import time

import dlib
import numpy as np


def read_pts(path):
    with open(path) as f:
        text = f.read()
    body = text[text.index("{") + 1 : text.index("}")]
    pts = np.array([[float(v) for v in line.split()] for line in body.strip().splitlines()])
    return pts - 1.0  # .pts is 1-based


def ipd_nme(pred, truth):
    left = truth[36:42].mean(axis=0)
    right = truth[42:48].mean(axis=0)
    d = np.linalg.norm(left - right)
    return np.linalg.norm(pred - truth, axis=1).mean() / d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--faces", required=True)
    ap.add_argument("--facecap-predictions", required=True)
    ap.add_argument("--facecap-model", required=True)
    ap.add_argument("--facecap-log", required=True)
    ap.add_argument("--work", required=True)
    a = ap.parse_args()

    rows = list(csv.DictReader(open(a.faces)))
    train = [r for r in rows if r["part"] == "other"]
    test = [r for r in rows if r["part"] == "predicted"]

    def rect(r):
        x, y, w, h = (float(r[k]) for k in ("x", "y", "width", "height"))
        return dlib.rectangle(int(round(x)), int(round(y)), int(round(x + w)), int(round(y + h)))

    images, boxes = [], []
    for r in train:
        img = dlib.load_grayscale_image(r["image"])
        pts = read_pts(r["pts"])
        parts = [dlib.point(int(round(p[0])), int(round(p[1]))) for p in pts]
        images.append(img)
        boxes.append([dlib.full_object_detection(rect(r), parts)])

    opts = dlib.shape_predictor_training_options()
    opts.num_threads = os.cpu_count() or 2
    opts.be_verbose = False
    t0 = time.time()
    predictor = dlib.train_shape_predictor(images, boxes, opts)
    train_s = time.time() - t0
    model_path = os.path.join(a.work, "dlib_ert.dat")
    predictor.save(model_path)

    nme_dlib, nme_fc, secs = [], [], []
    for r in test:
        img = dlib.load_grayscale_image(r["image"])
        truth = read_pts(r["pts"])
        t = time.perf_counter()
        s = predictor(img, rect(r))
        secs.append(time.perf_counter() - t)
        pred = np.array([[s.part(i).x, s.part(i).y] for i in range(s.num_parts)], dtype=float)
        nme_dlib.append(ipd_nme(pred, truth))
        fc = os.path.join(a.facecap_predictions, r["key"] + ".pts")
        if os.path.exists(fc):
            nme_fc.append(ipd_nme(read_pts(fc), truth))

    log = open(a.facecap_log).read()
    m = re.search(r"median ([0-9.]+) ms per face", log)
    fc_ms = m.group(1) if m else "?"
    print(f"faces: {len(train)} train, {len(test)} test")
    print("| method | NME (inter-pupil) | train s | ms / face | model MB |")
    print("|---|---:|---:|---:|---:|")
    print(f"| dlib ERT | {np.mean(nme_dlib):.4f} | {train_s:.1f} | {1e3 * np.median(secs):.3f} | {os.path.getsize(model_path) / 1e6:.1f} |")
    print(f"| facecap ({os.path.basename(a.facecap_model)}) | {np.mean(nme_fc):.4f} | see facetrain log | {fc_ms} | {os.path.getsize(a.facecap_model) / 1e6:.1f} |")


if __name__ == "__main__":
    main()
