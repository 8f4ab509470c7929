#!/usr/bin/env bash
# Summary of scripts/paper_experiment.sh's tables as markdown: per query folder, every
# (row, shots) as mean +- std over the training seeds (population std, as np.std), the
# AuXFT rel. rows (100 x auxft / last, 100 x auxft / oracle-single, on the means), the
# diagnostic run and the R^2 of pooled R1 from pooled concat.
#   scripts/paper_summary.sh RUN_DIR   (RUN_DIR holds table.csv, table_light.csv, ...)
set -euo pipefail
W=${1:?usage: paper_summary.sh RUN_DIR}

table() {  # table CSV TITLE
  [ -f "$1" ] || { echo "paper_summary: $1 is missing" >&2; exit 1; }
  echo "### $2"
  echo
  awk -F, '
    NR == 1 { next }
    NF != 8 { printf "paper_summary: %s:%d: expected 8 fields, got %d\n", FILENAME, FNR, NF > "/dev/stderr"; exit 1 }
    {
      key = $1 "," $4; if (!(key in n)) { order[++keys] = key; model[key] = $2 }
      n[key]++; seeds[key] = seeds[key] (n[key] > 1 ? " " : "") $3
      for (c = 5; c <= 8; ++c) if ($c != "") { s[key, c] += $c; q[key, c] += $c * $c; m[key, c]++ }
    }
    function ms(key, c,   mean, var) {
      if (!m[key, c]) return "-"
      mean = s[key, c] / m[key, c]; var = q[key, c] / m[key, c] - mean * mean
      return sprintf("%.1f ± %.1f", mean, var > 0 ? sqrt(var) : 0)
    }
    function mean(key, c) { return m[key, c] ? s[key, c] / m[key, c] : 0 }
    function rel(a, b, c) { return (m[a, c] && m[b, c] && mean(b, c) != 0) ? sprintf("%.1f%%", 100 * mean(a, c) / mean(b, c)) : "-" }
    END {
      print "| row | model | shots | seeds | gt-top1 % | retrieval acc % | mAP50-95 (fine) | mAP50 (fine) |"
      print "|---|---|---|---|---|---|---|---|"
      for (i = 1; i <= keys; ++i) {
        k = order[i]; split(k, p, ",")
        printf "| %s | %s | %s | %s | %s | %s | %s | %s |\n", p[1], model[k], p[2], seeds[k], ms(k, 5), ms(k, 6), ms(k, 7), ms(k, 8)
      }
      for (shots = 1; shots <= 5; shots += 4) {
        a = "auxft," shots
        if (!(a in n) || !(("last," shots) in n)) continue
        printf "| AuXFT rel. last | | %d | | %s | %s | %s | %s |\n", shots, rel(a, "last," shots, 5), rel(a, "last," shots, 6), rel(a, "last," shots, 7), rel(a, "last," shots, 8)
        printf "| AuXFT rel. oracle-single | | %d | | %s | %s | %s | %s |\n", shots, rel(a, "oracle-single," shots, 5), rel(a, "oracle-single," shots, 6), rel(a, "oracle-single," shots, 7), rel(a, "oracle-single," shots, 8)
      }
    }' "$1"
  echo
}

r2() {  # the r2 columns of the auxft rows of every *_full.csv of val_crop
  echo "### R^2 of pooled R1 fitted from pooled concat (same model, GT query boxes, val_crop)"
  echo
  echo "| run | shots row | R^2 in-sample | R^2 held-out |"
  echo "|---|---|---|---|"
  for f in "$W"/parts/*_m3_full.csv; do
    awk -F, -v run="$(basename "$f" _m3_full.csv)" '
      NR == 1 { for (i = 1; i <= NF; ++i) col[$i] = i; next }
      $1 == "auxft" && ("r2_in" in col) && !done++ { printf "| %s | %s | %s | %s |\n", run, $col["shots"], $col["r2_in"], $col["r2_heldout"] }' "$f"
  done
  echo
}

echo "## The paper's experiment ($(date -u +%Y-%m-%d), $W)"
echo
table "$W/table.csv" "Queries val_crop (light + dark; the reference's default)"
table "$W/table_light.csv" "Queries val_crop_light"
table "$W/table_dark.csv" "Queries val_crop_dark"
table "$W/diagnostic.csv" "Diagnostic: detector frozen (NODISTILL), only the Translator trained; val_crop"
r2
