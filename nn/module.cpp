// Module registry, state-dict enumeration and loading (see nn/module.h).
#include "nn/module.h"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <map>
#include <sstream>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "nn/frozen/builder.h"

namespace auxft::nn {

namespace {
std::string join(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}
bool is_float(DType dt) { return dt == DType::f32 || dt == DType::f64; }

std::atomic<bool> g_verbose_load_errors{false};

// "\n  <label>: <name>" for the first 3 names (all when verbose), then how many more.
void list_names(std::ostringstream& os, const char* label, const std::vector<std::string>& names) {
  const size_t shown = verbose_load_errors() ? names.size() : std::min<size_t>(names.size(), 3);
  for (size_t i = 0; i < shown; ++i) os << "\n  " << label << ": " << names[i];
  if (shown < names.size()) os << "\n  ... and " << names.size() - shown << " more " << label << " (--verbose lists all)";
}
}  // namespace

void set_verbose_load_errors(bool verbose) { g_verbose_load_errors = verbose; }
bool verbose_load_errors() { return g_verbose_load_errors; }

std::string LoadReport::summary() const {
  std::ostringstream os;
  os << "Transferred " << loaded.size() << "/" << model_entries << " items";
  for (const auto& n : missing) os << "\n  missing in file:      " << n;
  for (const auto& n : unexpected) os << "\n  not in model:         " << n;
  for (const auto& m : mismatched)
    os << "\n  shape mismatch:       " << m.name << " expected " << shape_str(m.expected) << " found "
       << shape_str(m.found);
  return os.str();
}

template <typename F>
void Module::visit(const std::string& prefix, F&& f) const {
  for (const Slot& s : params_) f(join(prefix, s.name), s, true);
  for (const Slot& s : buffers_) f(join(prefix, s.name), s, false);
  for (const auto& [name, child] : children_) child->visit(join(prefix, name), f);
}

void Module::train(bool on) {
  training_ = on;
  for (auto& [name, child] : children_) child->train(on);
}

NamedTensors Module::named_parameters(bool trainable_only) const {
  NamedTensors out;
  visit("", [&](const std::string& n, const Slot& s, bool is_param) {
    if (is_param && (!trainable_only || s.trainable)) out.emplace_back(n, *s.tensor);
  });
  return out;
}

NamedTensors Module::named_buffers() const {
  NamedTensors out;
  visit("", [&](const std::string& n, const Slot& s, bool is_param) {
    if (!is_param) out.emplace_back(n, *s.tensor);
  });
  return out;
}

NamedTensors Module::state_dict() const {
  NamedTensors out;
  visit("", [&](const std::string& n, const Slot& s, bool) { out.emplace_back(n, *s.tensor); });
  return out;
}

std::vector<std::pair<std::string, Module*>> Module::named_modules() const {
  std::vector<std::pair<std::string, Module*>> out;
  // Pre-order walk with explicit prefixes (const_cast: the registry hands out
  // mutable pointers to children the caller owns through the root).
  std::vector<std::pair<std::string, const Module*>> stack{{"", this}};
  while (!stack.empty()) {
    auto [prefix, m] = stack.back();
    stack.pop_back();
    out.emplace_back(prefix, const_cast<Module*>(m));
    for (auto it = m->children_.rbegin(); it != m->children_.rend(); ++it)
      stack.emplace_back(join(prefix, it->first), it->second.get());
  }
  return out;
}

int64_t Module::num_parameters(bool trainable_only) const {
  int64_t n = 0;
  for (const auto& [name, t] : named_parameters(trainable_only)) n += t.numel();
  return n;
}

LoadReport Module::load_state_dict(const NamedTensors& entries, LoadMode mode, const std::string& source,
                                   bool print) {
  std::map<std::string, const Tensor*> given;
  for (const auto& [n, t] : entries) given[n] = &t;
  LoadReport rep;
  std::vector<std::pair<Tensor*, const Tensor*>> copies;
  std::map<std::string, bool> seen;
  visit("", [&](const std::string& n, const Slot& s, bool) {
    ++rep.model_entries;
    seen[n] = true;
    auto it = given.find(n);
    if (it == given.end()) {
      rep.missing.push_back(n);
    } else if (it->second->shape() != s.tensor->shape()) {
      rep.mismatched.push_back({n, s.tensor->shape(), it->second->shape()});
    } else {
      copies.emplace_back(s.tensor, it->second);
      rep.loaded.push_back(n);
    }
  });
  for (const auto& [n, t] : entries)
    if (!seen.count(n)) rep.unexpected.push_back(n);

  if (mode == LoadMode::strict && !rep.complete()) {
    std::ostringstream os;
    os << "load_state_dict: " << source << " does not match the model (" << rep.missing.size()
       << " missing, " << rep.unexpected.size() << " unexpected, " << rep.mismatched.size()
       << " wrong shape)";
    std::vector<std::string> shapes;
    for (const auto& m : rep.mismatched)
      shapes.push_back(m.name + " expected " + shape_str(m.expected) + " found " + shape_str(m.found));
    list_names(os, "shape mismatch", shapes);
    list_names(os, "missing", rep.missing);
    list_names(os, "unexpected", rep.unexpected);
    throw std::runtime_error(os.str());
  }
  NoGradGuard no_grad;
  for (auto [dst, src] : copies) {
    if (!is_float(dst->dtype()) && is_float(src->dtype())) {
      // An integer buffer (num_batches_tracked) stored as float: round it.
      dst->fill_(static_cast<double>(static_cast<int64_t>(src->item() + 0.5)));
    } else {
      dst->copy_(*src);
    }
  }
  if (mode == LoadMode::partial && print) std::fprintf(stderr, "%s: %s\n", source.c_str(), rep.summary().c_str());
  return rep;
}

void Module::to(DType dt) {
  if (!is_float(dt)) throw std::invalid_argument("Module::to: only f32/f64 are allowed");
  auto convert = [&](Slot& s) {
    if (!s.tensor->defined() || !is_float(s.tensor->dtype()) || s.tensor->dtype() == dt) return;
    const bool grad = s.tensor->requires_grad();
    Tensor t = s.tensor->to(dt);
    t.set_name(s.tensor->name());
    if (grad) t.requires_grad_(true);
    *s.tensor = t;
  };
  for (Slot& s : params_) convert(s);
  for (Slot& s : buffers_) convert(s);
  for (auto& [n, c] : children_) c->to(dt);
}

void Module::zero_grad() {
  for (Slot& s : params_) s.tensor->zero_grad();
  for (auto& [n, c] : children_) c->zero_grad();
}

void Module::freeze(bool frozen) {
  for (Slot& s : params_) {
    s.trainable = !frozen;
    if (s.tensor->defined()) s.tensor->requires_grad_(!frozen);
  }
  for (auto& [n, c] : children_) c->freeze(frozen);
}

void Module::bind_parameters(const std::vector<Tensor>& leaves) {
  std::vector<Tensor*> slots;
  visit("", [&](const std::string&, const Slot& s, bool is_param) {
    if (is_param && s.trainable) slots.push_back(s.tensor);
  });
  if (slots.size() != leaves.size())
    throw std::invalid_argument("bind_parameters: model has " + std::to_string(slots.size()) +
                                " trainable parameters, got " + std::to_string(leaves.size()));
  for (size_t i = 0; i < slots.size(); ++i) {
    if (leaves[i].shape() != slots[i]->shape())
      shape_error("bind_parameters", "parameter " + std::to_string(i) + " has shape " +
                                         shape_str(slots[i]->shape()) + ", got " + shape_str(leaves[i].shape()));
    *slots[i] = leaves[i];
  }
}

void Module::register_parameter(const std::string& name, Tensor* slot, bool trainable) {
  if (slot->defined()) slot->requires_grad_(trainable);
  params_.push_back({name, slot, trainable});
}

void Module::register_buffer(const std::string& name, Tensor* slot) { buffers_.push_back({name, slot, false}); }

void ModuleList::push_back(std::shared_ptr<Module> m) {
  register_module(std::to_string(children().size()), std::move(m));
}

void Sequential::push_back(std::shared_ptr<UnaryModule> m) {
  items_.push_back(m);
  register_module(std::to_string(items_.size() - 1), std::move(m));
}

Tensor Sequential::forward_impl(const Tensor& x) {
  Tensor y = x;
  for (auto& m : items_) y = m->forward(y);
  return y;
}

int Sequential::emit(frozen::Builder& b, int x) const {
  for (const auto& m : items_) {
    const auto* item = dynamic_cast<const FreezableUnary*>(m.get());
    if (!item) throw std::logic_error("frozen graph: " + b.path() + "." + m->name() + " has no frozen form");
    const frozen::Builder::Scope in_item = b.enter(m->name());
    x = item->emit(b, x);
  }
  return x;
}

}  // namespace auxft::nn
