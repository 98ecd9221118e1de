#!/usr/bin/env python3
"""Join 300-W folders into one training manifest (the manifest.csv facecap::io::Dataset reads),
paths made absolute, parts in the order given:

  join-manifests.py OUT.csv [--real-from PROFILED_DIR | --rows DIR]...

  --real-from PROFILED_DIR  the real photos a `facesynth profile` folder was made from (the
                            sources its quality.csv lists, dropped or not), subset "real", no box
                            (the training config's box rule derives one)
  --rows DIR                the training rows of DIR/manifest.csv (facesynth dataset or profile
                            output), with their boxes

Used by scripts/synth-to-real*.sh. Prints the row count of each part to stderr."""
import argparse
import csv
import os
import sys


def real_rows(folder):
    seen = []
    with open(os.path.join(folder, "quality.csv")) as f:
        for r in csv.DictReader(f):
            if r["source"] not in seen:
                seen.append(r["source"])
    for s in seen:
        s = os.path.abspath(s)
        yield [s, os.path.splitext(s)[0] + ".pts", "train", "real", "", "", "", ""]


def manifest_rows(folder):
    with open(os.path.join(folder, "manifest.csv")) as f:
        for r in csv.DictReader(f):
            if r["split"] == "train":
                yield [os.path.abspath(os.path.join(folder, r["image"])),
                       os.path.abspath(os.path.join(folder, r["pts"])),
                       "train", r["subsets"], r["x"], r["y"], r["w"], r["h"]]


class Part(argparse.Action):
    def __call__(self, parser, namespace, value, option=None):
        namespace.parts.append((option, value))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out")
    p.add_argument("--real-from", action=Part, dest="parts", default=[])
    p.add_argument("--rows", action=Part, dest="parts", default=[])
    args = p.parse_args()
    if not args.parts:
        p.error("give at least one --real-from or --rows")
    tmp = args.out + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["image", "pts", "split", "subsets", "x", "y", "w", "h"])
        for option, folder in args.parts:
            rows = list(real_rows(folder) if option == "--real-from" else manifest_rows(folder))
            w.writerows(rows)
            print(f"{args.out}: {len(rows)} rows {option} {folder}", file=sys.stderr)
    os.replace(tmp, args.out)


if __name__ == "__main__":
    main()
