"""dlib's ERT shape predictor on the faces and boxes facecap exported, and the benchmark table.

Train mode (default): reads faces.csv (image, pts, key, part, x, y, width, height; 0-based
boxes) written by `facetrain predict`: part "other" trains, part "predicted" tests. Trains dlib
(default options, `--threads` threads), writes its predictions as 1-based .pts files under
`--out` (named by key, so `faceeval ced --pred` scores them like facecap's), and appends its
training time, peak memory, model size and median single-thread time per face to `--facts`.

Time mode (`--time MODEL`): one timing round of a predictor kept with `--keep-model`, printing
the median ms per face (bench-dlib.sh interleaves these rounds with facecap's).

Table mode (`--table`): joins `--facts` with faceeval's per_image.csv under `--scores` into
table.md / table.csv: mean, median, failure rate (NME > 0.08) and AUC@0.08 of the inter-pupil
NME per method, with the run facts; with `--timing`, each method's time per face is the median
over the interleaved rounds instead of the single pass after its training.

dlib's Python API takes integer part positions (dlib.point), so its training targets are the
annotations rounded to the pixel and its predictions are whole pixels; that is dlib's, not this
script's, limit.
"""
import argparse
import csv
import os
import resource
import time

import numpy as np


def read_pts(path):
    with open(path) as f:
        text = f.read()
    body = text[text.index("{") + 1 : text.index("}")]
    pts = np.array([[float(v) for v in line.split()] for line in body.strip().splitlines()])
    return pts - 1.0  # .pts is 1-based


def write_pts(path, pts):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(f"version: 1\nn_points: {len(pts)}\n{{\n")
        for x, y in pts:
            f.write(f"{x + 1.0:.3f} {y + 1.0:.3f}\n")
        f.write("}\n")
    os.replace(tmp, path)


def train(a):
    import dlib

    rows = list(csv.DictReader(open(a.faces)))
    train_rows = [r for r in rows if r["part"] == "other"]
    test = [r for r in rows if r["part"] == "predicted"]

    def rect(r):
        x, y, w, h = (float(r[k]) for k in ("x", "y", "width", "height"))
        return dlib.rectangle(int(round(x)), int(round(y)), int(round(x + w)), int(round(y + h)))

    t0 = time.time()
    images, boxes = [], []
    for r in train_rows:
        img = dlib.load_grayscale_image(r["image"])
        pts = read_pts(r["pts"])
        parts = [dlib.point(int(round(p[0])), int(round(p[1]))) for p in pts]
        images.append(img)
        boxes.append([dlib.full_object_detection(rect(r), parts)])

    opts = dlib.shape_predictor_training_options()
    opts.num_threads = a.threads
    opts.be_verbose = False
    predictor = dlib.train_shape_predictor(images, boxes, opts)
    train_s = time.time() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
    os.makedirs(a.out, exist_ok=True)
    model_path = os.path.join(a.out, "dlib_ert.dat")
    predictor.save(model_path)

    secs = []
    for r in test:
        img = dlib.load_grayscale_image(r["image"])
        t = time.perf_counter()
        s = predictor(img, rect(r))
        secs.append(time.perf_counter() - t)
        pred = np.array([[s.part(i).x, s.part(i).y] for i in range(s.num_parts)], dtype=float)
        write_pts(os.path.join(a.out, r["key"] + ".pts"), pred)
    size_mb = os.path.getsize(model_path) / 1e6
    if a.keep_model:
        os.replace(model_path, a.keep_model)
    else:
        os.remove(model_path)
    print(f"dlib ERT: {len(train_rows)} train, {len(test)} test faces; trained in {train_s:.1f} s "
          f"on {a.threads} threads, {peak_mb} MB peak; {1e3 * np.median(secs):.3f} ms per face")
    with open(a.facts, "a") as f:
        f.write(f"dlib-ERT,dlib {dlib.__version__} defaults,{train_s:.1f},{peak_mb},{a.threads},"
                f"{size_mb:.2f},{1e3 * np.median(secs):.3f}\n")


def time_only(a):
    """One timing round: the saved predictor on the test faces, images decoded beforehand."""
    import dlib

    rows = [r for r in csv.DictReader(open(a.faces)) if r["part"] == "predicted"]
    predictor = dlib.shape_predictor(a.time)
    secs = []
    for r in rows:
        img = dlib.load_grayscale_image(r["image"])
        x, y, w, h = (float(r[k]) for k in ("x", "y", "width", "height"))
        box = dlib.rectangle(int(round(x)), int(round(y)), int(round(x + w)), int(round(y + h)))
        t = time.perf_counter()
        predictor(img, box)
        secs.append(time.perf_counter() - t)
    print(f"{1e3 * np.median(secs):.3f}")


def round_medians(path):
    """Per method, the median over the interleaved timing rounds of timing.csv (if any)."""
    if not path or not os.path.exists(path):
        return {}, 0
    per = {}
    for r in csv.DictReader(open(path)):
        per.setdefault(r["method"], []).append(float(r["ms_per_face"]))
    rounds = max((len(v) for v in per.values()), default=0)
    return {m: f"{np.median(v):.3f}" for m, v in per.items()}, rounds


def table(a):
    facts = list(csv.DictReader(open(a.facts)))
    timed, rounds = round_medians(a.timing)
    nme = {}
    for r in csv.DictReader(open(os.path.join(a.scores, "per_image.csv"))):
        v = float(r["nme"]) if r["nme"] not in ("", "nan") else float("inf")
        nme.setdefault(r["method"], []).append(v)
    ms_label = f"ms per face (1 thread, median of {rounds} interleaved rounds)" if rounds else "ms per face (1 thread)"
    header = ["method", "mean NME %", "median %", "failure > 8 %", "AUC@0.08",
              ms_label, "model MB", "training s", "training threads", "peak MB"]
    lines = []
    for f in facts:
        e = np.array(nme[f["method"]])
        grid = np.linspace(0.0, 0.08, 801)
        ced = np.array([(e <= g).mean() for g in grid])
        trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy 2 renamed it
        auc = trapezoid(ced, grid) / 0.08
        lines.append([f["method"], f"{100 * e[np.isfinite(e)].mean():.2f}", f"{100 * np.median(e):.2f}",
                      f"{100 * (e > 0.08).mean():.1f} %", f"{auc:.3f}", timed.get(f["method"], f["ms_per_face"]), f["model_mb"],
                      f["train_s"], f["threads"], f["peak_mb"]])
    with open(os.path.join(a.out, "table.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(lines)
    md = [f"Box rule: `{a.box_rule}`; {len(next(iter(nme.values())))} held-out faces; inter-pupil NME.", "",
          "| " + " | ".join(header) + " |", "|---" + "|---:" * (len(header) - 1) + "|"]
    md += ["| " + " | ".join(l) + " |" for l in lines]
    text = "\n".join(md) + "\n"
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write(text)
    print(text)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--faces")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", required=True)
    ap.add_argument("--facts", required=True)
    ap.add_argument("--scores")
    ap.add_argument("--box-rule", default="derived")
    ap.add_argument("--keep-model", metavar="PATH", help="keep the trained predictor at PATH")
    ap.add_argument("--time", metavar="MODEL", help="time a saved predictor on the test faces only")
    ap.add_argument("--timing", help="timing.csv of interleaved rounds (table mode)")
    a = ap.parse_args()
    if a.table:
        table(a)
    elif a.time:
        time_only(a)
    else:
        train(a)


if __name__ == "__main__":
    main()
