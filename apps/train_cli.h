// The command-line binding of the train option table (train/train_options.def),
// shared by `auxft train` (apps/cmd_train.cpp, where it is defined) and
// `auxft finetune-head` (apps/cmd_finetune.cpp).
#pragma once

#include <CLI/CLI.hpp>

#include <memory>
#include <set>
#include <string>

#include "train/train_options.h"

namespace auxft::apps {

// One row of the table as a CLI11 option of cmd, bound to *o; the help shows
// *o's current value as the default where the row says so.
void add_train_option(CLI::App& cmd, const std::shared_ptr<train::TrainOptions>& o,
                      const train::TrainOptionInfo& info);

// The options given on the command line, by long name without "--" (for --resume's check).
std::set<std::string> given_options(const CLI::App& cmd);

}  // namespace auxft::apps
