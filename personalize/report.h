// The episodic evaluation's table, laid out like the paper's Table I: one
// row per (features, learner, shots) with mAP50-95 and retrieval accuracy as
// mean +- std over the episodes, ms per image (query inference, enrollment),
// peak memory and model size; as aligned text or CSV.
#pragma once

#include <string>
#include <vector>

#include "personalize/episodic.h"

namespace auxft::personalize {

struct ReportRow {
  std::string features, learner;
  int shots = 1;
  bool coarse = false;
  int64_t dim = 0;
  EpisodicSummary summary;
  double peak_mib = 0;   // process peak resident memory after the run (MiB)
  double size_mb = 0;    // fp32 parameters used at inference (MB = 1e6 bytes)
  std::string size_note; // e.g. "+ oracle"
};

std::string format_table(const std::vector<ReportRow>& rows, const std::string& title);
std::string format_csv(const std::vector<ReportRow>& rows);

// Peak resident set size of this process so far, MiB (getrusage).
double peak_rss_mib();

}  // namespace auxft::personalize
