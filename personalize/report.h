// The episodic evaluation's table, laid out like the paper's Table I: one
// row per (features, learner, shots) with the model it used (base /
// distilled / single), mAP50-95 and retrieval accuracy as mean +- std over the
// episodes, ms per image (query inference, enrollment), peak memory and model
// size; the non-episodic upper-limit row (shots, learner, dim shown as "-");
// as aligned text or CSV. Under it the "rel." rows of Table I, and the
// machine-readable table of issue 11 (--table-csv).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "personalize/episodic.h"

namespace auxft::personalize {

// The row name of the non-episodic upper limit (personalize/upper_limit.h).
inline constexpr const char* kUpperLimitRow = "upper-limit";

struct ReportRow {
  std::string features, learner;
  std::string model;     // which checkpoint the row used: "base", "distilled" or "single"
  int shots = 1;
  bool coarse = false;
  int64_t dim = 0;
  EpisodicSummary summary;
  double peak_mib = 0;   // process peak resident memory after the run (MiB)
  double size_mb = 0;    // fp32 parameters used at inference (MB = 1e6 bytes)
  std::string size_note; // e.g. "+ oracle"
  std::optional<double> r2_in, r2_heldout;  // --r2-concat (feature_fit.h), on the auxft rows
  bool is_upper_limit() const { return features == kUpperLimitRow; }
};

std::string format_table(const std::vector<ReportRow>& rows, const std::string& title);
// --csv: every column of the table (means and stds), then r2_in,r2_heldout when any row has them.
std::string format_csv(const std::vector<ReportRow>& rows);

// Table I's "rel." rows: for every auxft row and the `against` row (last for
// "rel. baseline", oracle-single for "rel. oracle") of the same learner,
// shots and coarse setting, 100 * auxft / against per metric mean; NaN where
// the other's mean is 0; gt_top1 only when both rows computed it.
struct RelativeRow {
  std::string against, learner;
  int shots = 1;
  double map50_95 = 0, map50 = 0, accuracy = 0;
  std::optional<double> gt_top1;
};
std::vector<RelativeRow> relative_rows(const std::vector<ReportRow>& rows);
// The lines printed under the table ("" when there is no pair).
std::string format_relative(const std::vector<RelativeRow>& rel);

// --table-csv: header row,model,seed,shots,gt_acc,acc,map50_95,map50, one
// line per (row, shots) in the rows' order, means in % with %.4f; gt_acc
// empty when not computed and for the upper limit, which is written once per
// shots value of the episodic rows (the same numbers) so that a program can
// join on shots. Throws std::invalid_argument when two episodic rows share
// (features, shots) (e.g. two learners: the format has no learner column).
std::string format_table_csv(const std::vector<ReportRow>& rows, int seed);

// Peak resident set size of this process so far, MiB (getrusage).
double peak_rss_mib();

}  // namespace auxft::personalize
