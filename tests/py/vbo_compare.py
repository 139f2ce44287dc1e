#!/usr/bin/env python3
"""Two .vbo files compared section by section, by reading their text (no roadlog code):
the [header] titles, the [channel units], the [column names] and every data value by column
name (as floats, so `+00331.26` equals `+0331.260`).

Usage: vbo_compare.py A.vbo B.vbo  -> JSON on stdout:
  {"columns": [A's, B's], "header": [..], "units": [..], "rows": [n_a, n_b],
   "differing_values": N, "examples": [...]}
"""
import json
import sys


def sections(path):
    text = open(path, "rb").read().decode("latin-1")
    out, name = {}, None
    for line in text.splitlines():
        t = line.strip()
        if t.startswith("[") and t.endswith("]"):
            name = t[1:-1].lower()
            out.setdefault(name, [])
            continue
        if t and name is not None:
            out[name].append(t)
    return out


def main(a_path, b_path):
    a, b = sections(a_path), sections(b_path)
    ca, cb = a["column names"][0].split(), b["column names"][0].split()
    ra = [dict(zip(ca, r.split())) for r in a["data"] if len(r.split()) == len(ca)]
    rb = [dict(zip(cb, r.split())) for r in b["data"] if len(r.split()) == len(cb)]
    differing, examples = 0, []
    for i, (x, y) in enumerate(zip(ra, rb)):
        for c in ca:
            if c not in y:
                continue
            if float(x[c]) != float(y[c]):
                differing += 1
                if len(examples) < 5:
                    examples.append({"row": i, "column": c, "a": x[c], "b": y[c]})
    print(json.dumps({
        "columns": [ca, cb],
        "header": [a.get("header", []), b.get("header", [])],
        "units": [a.get("channel units", []), b.get("channel units", [])],
        "rows": [len(ra), len(rb)],
        "differing_values": differing,
        "examples": examples,
    }))


main(sys.argv[1], sys.argv[2])
