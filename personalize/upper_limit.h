// The non-episodic "Upper limit (no personalization, coarse)" row of Table I
// (auxft.md §6.5, the reference's eval_dataset.py): no support, no learner;
// the detector's own COARSE predictions on the query images (the query pass's
// NMS: conf 0.001, IoU 0.6, one label per box, at most 300) are un-letterboxed
// and clipped as clean_predictions does and scored with the same Metrics as an
// episode, over the coarse classes: a GT box's class is idmap(fine).
//   mAP50-95, mAP50 = EpisodeMetrics over all query images together
//   accuracy = 100 * images with any prediction of one of the image's GT coarse classes / images
// The query images are the set's query folder (POD: the --val-mode folder;
// PerSeg, CORe50, iCub: the whole folder, as the reference's tset).
#pragma once

#include <vector>

#include "personalize/episodic.h"

namespace auxft::personalize {

// Adds one image's coarse detections (f.dets, canvas pixels) and GT (fine ids
// mapped through idmap) to m. Throws std::runtime_error naming meta_file when
// a GT fine id has no idmap entry.
void add_upper_limit_image(const ImageFeatures& f, const std::vector<int>& idmap, const std::string& meta_file,
                           EpisodeMetrics& m);

// The row over every query image of set, from cache (whose extractor's
// detector gives the boxes: the base model in the paper's protocol). One
// "episode": the summary's means are the numbers, its stds 0.
EpisodicSummary upper_limit(const EvalSet& set, FeatureCache& cache);

}  // namespace auxft::personalize
