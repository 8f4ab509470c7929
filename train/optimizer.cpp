#include "train/optimizer.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "train/flat_buffer.h"
#include "util/parse.h"

namespace auxft::train {

Optimizer::Optimizer(std::vector<ParamGroup> groups, std::vector<std::string> slot_names)
    : groups_(std::move(groups)), slot_names_(std::move(slot_names)) {
  std::vector<FlatSpec> specs;
  for (const ParamGroup& g : groups_) {
    group_start_.push_back(specs.size());
    for (const Tensor& p : g.params) {
      if (!p.requires_grad() || !p.is_leaf() || !p.is_contiguous())
        throw std::invalid_argument("optimizer: parameter '" + p.name() + "' of group '" + g.name +
                                    "' must be a contiguous leaf that requires grad");
      specs.push_back({p.shape(), p.dtype()});
    }
  }
  group_start_.push_back(specs.size());  // the end of the last group
  for (size_t k = 0; k < slot_names_.size(); ++k) {
    slots_.push_back(make_flat_views(specs));
    used_.emplace_back(specs.size(), false);
  }
}

void Optimizer::zero_grad() {
  for (ParamGroup& g : groups_)
    for (Tensor& p : g.params) p.zero_grad();
}

size_t Optimizer::flat_index(size_t group, size_t index) const { return group_start_[group] + index; }

// The slot buffers were laid out for the parameters given at construction.
void Optimizer::check_layout() const {
  bool same = groups_.size() + 1 == group_start_.size();
  for (size_t gi = 0; same && gi < groups_.size(); ++gi) {
    same = groups_[gi].params.size() == group_start_[gi + 1] - group_start_[gi];
    for (size_t i = 0; same && !slots_.empty() && i < groups_[gi].params.size(); ++i)
      same = groups_[gi].params[i].shape() == slots_[0][flat_index(gi, i)].shape();
  }
  if (!same) throw std::logic_error("optimizer: the parameter groups changed after the optimizer was made");
}

Tensor& Optimizer::slot(size_t group, size_t index, size_t kind) {
  const size_t k = flat_index(group, index);
  used_[kind][k] = true;
  return slots_[kind][k];
}

std::vector<ParamUpdate> Optimizer::step_items() {
  check_layout();
  std::vector<ParamUpdate> items;
  for (size_t gi = 0; gi < groups_.size(); ++gi) {
    const ParamGroup& g = groups_[gi];
    for (size_t i = 0; i < g.params.size(); ++i) {
      const Tensor& p = g.params[i];
      const Tensor grad = p.grad();
      if (!grad.defined()) continue;
      ParamUpdate item{p.dtype(), nullptr, nullptr, nullptr, nullptr, p.numel(), g.lr, g.weight_decay};
      dispatch_float("optimizer", p.dtype(), [&](auto tag) {  // data<T>() checks every dtype here, outside the threads
        using T = decltype(tag);
        item.param = p.data<T>();
        item.grad = grad.data<T>();
        if (slot_names_.size() > 0) item.slot0 = slot(gi, i, 0).data<T>();
        if (slot_names_.size() > 1) item.slot1 = slot(gi, i, 1).data<T>();
      });
      items.push_back(item);
    }
  }
  return items;
}

std::vector<std::pair<std::string, Tensor>> Optimizer::state() const {
  std::map<std::string, Tensor> sorted(foreign_);
  for (size_t gi = 0; gi < groups_.size(); ++gi)
    for (size_t i = 0; i < groups_[gi].params.size(); ++i)
      for (size_t kind = 0; kind < slot_names_.size(); ++kind)
        if (used_[kind][flat_index(gi, i)])
          sorted[groups_[gi].name + "." + std::to_string(i) + "." + slot_names_[kind]] = slots_[kind][flat_index(gi, i)];
  std::vector<std::pair<std::string, Tensor>> out(sorted.begin(), sorted.end());
  out.emplace_back("steps", Tensor::scalar(static_cast<double>(steps_), DType::f64));
  return out;
}

namespace {

// The flat index of the parameter a "<group>.<index>.<slot>" key names, if
// one has the entry's shape (the first such group when names repeat).
std::optional<size_t> find_parameter(const std::vector<ParamGroup>& groups, const std::vector<size_t>& group_start,
                                     const std::string& key, const Shape& shape, std::string& slot_name) {
  const size_t dot1 = key.find('.'), dot2 = key.find('.', dot1 + 1);
  if (dot1 == std::string::npos || dot2 == std::string::npos) return std::nullopt;
  const std::string gname = key.substr(0, dot1);
  size_t idx = SIZE_MAX;  // "adam.x.m": not an index, so it matches no parameter
  try {
    idx = static_cast<size_t>(util::parse_uint64(key.substr(dot1 + 1, dot2 - dot1 - 1), "optimizer state"));
  } catch (const std::exception&) {
  }
  slot_name = key.substr(dot2 + 1);
  for (size_t gi = 0; gi < groups.size(); ++gi)
    if (groups[gi].name == gname && idx < groups[gi].params.size() && groups[gi].params[idx].shape() == shape)
      return group_start[gi] + idx;
  return std::nullopt;
}

}  // namespace

void Optimizer::load_state(const std::vector<std::pair<std::string, Tensor>>& state) {
  // By name, the last entry winning, checked in name order before anything changes.
  std::map<std::string, const Tensor*> entries;
  const Tensor* steps = nullptr;
  for (const auto& [k, t] : state) {
    if (k == "steps") steps = &t;
    else entries[k] = &t;
  }
  if (!steps) throw std::invalid_argument("optimizer state: missing 'steps'");
  struct Known {
    size_t kind, flat;
    const Tensor* value;
  };
  std::vector<Known> known;
  std::map<std::string, Tensor> foreign;
  for (const auto& [k, t] : entries) {
    std::string slot_name;
    const std::optional<size_t> flat = find_parameter(groups_, group_start_, k, t->shape(), slot_name);
    if (!flat) throw std::invalid_argument("optimizer state: entry '" + k + "' " + shape_str(t->shape()) +
                                           " matches no parameter");
    const auto it = std::find(slot_names_.begin(), slot_names_.end(), slot_name);
    if (it == slot_names_.end()) foreign[k] = t->clone();
    else known.push_back({static_cast<size_t>(it - slot_names_.begin()), *flat, t});
  }
  for (size_t kind = 0; kind < slots_.size(); ++kind)
    for (size_t k = 0; k < slots_[kind].size(); ++k) {
      slots_[kind][k].zero_();
      used_[kind][k] = false;
    }
  for (const Known& e : known) {
    slots_[e.kind][e.flat].copy_(*e.value);
    used_[e.kind][e.flat] = true;
  }
  foreign_ = std::move(foreign);
  steps_ = static_cast<int64_t>(steps->item());
}


}  // namespace auxft::train
