#include "nn/torch_checkpoint.h"

#include "core/float16.h"

#include <bit>
#include <cstring>
#include <stdexcept>

namespace auxft::nn {
namespace {

constexpr int kMaxModuleDepth = 64;  // ultralytics trees are ~5 deep; a cycle or a crafted chain stops here

template <typename T> T load(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

double element(const char* p, const std::string& type) {
  if (type == "torch.FloatStorage") return load<float>(p);
  if (type == "torch.DoubleStorage") return load<double>(p);
  if (type == "torch.HalfStorage") return core::half_to_float(load<uint16_t>(p));
  return core::bf16_to_float(load<uint16_t>(p));  // BFloat16Storage
}

}  // namespace

TorchCheckpoint::TorchCheckpoint(const std::string& path) : zip_(path) {
  if (zip_.has(zip_.archive_name() + "/byteorder") && zip_.archive_entry("byteorder") != "little")
    throw std::runtime_error(path + ": storages are big-endian ('byteorder' entry); only little-endian files are read");
  pickle_ = unpickle(zip_.archive_entry("data.pkl"), path + ": " + zip_.archive_name() + "/data.pkl");
}

bool TorchCheckpoint::is_module(const PyValue& v) {
  return v.is(PyKind::object) && v.attr("_modules") && v.attr("_parameters");
}

bool TorchCheckpoint::is_tensor_dict(const PyValue& v) {
  if (!v.is(PyKind::dict) || v.entries.empty()) return false;
  for (const auto& [k, t] : v.entries)
    if (!t->is(PyKind::tensor)) return false;
  return true;
}

Tensor TorchCheckpoint::tensor(const PyValue& t, const std::string& name) const {
  const std::string where = path() + ": tensor '" + name + "'";
  const PyValue& s = *t.storage;
  const std::string type = s.storage_type;
  const bool is_long = type == "torch.LongStorage";
  const bool is_float = type == "torch.FloatStorage" || type == "torch.DoubleStorage" ||
                        type == "torch.HalfStorage" || type == "torch.BFloat16Storage";
  if (!is_long && !is_float)
    throw std::runtime_error(where + ": storage " + type + " is not read (floating types and int64 only)");
  const size_t esize = type == "torch.HalfStorage" || type == "torch.BFloat16Storage" ? 2
                       : type == "torch.FloatStorage"                                  ? 4 : 8;
  const std::string_view bytes = zip_.archive_entry("data/" + s.text);
  if (static_cast<uint64_t>(s.numel) > bytes.size() / esize)
    throw std::runtime_error(where + ": storage '" + s.text + "' claims " + std::to_string(s.numel) +
                             " elements, the archive holds " + std::to_string(bytes.size()) + " bytes");
  // The last element the view reaches must lie inside the storage.
  int64_t numel = 1, last = t.offset;
  Shape shape;
  for (size_t d = 0; d < t.sizes.size(); ++d) {
    if (__builtin_mul_overflow(numel, t.sizes[d], &numel)) throw std::runtime_error(where + ": size overflows");
    shape.push_back(t.sizes[d]);
  }
  for (size_t d = 0; d < t.sizes.size() && numel > 0; ++d) {
    int64_t reach = 0;
    if (__builtin_mul_overflow(t.sizes[d] - 1, t.strides[d], &reach) || __builtin_add_overflow(last, reach, &last))
      throw std::runtime_error(where + ": strides overflow");
  }
  if (numel > 0 && last >= s.numel)
    throw std::runtime_error(where + ": the view (offset " + std::to_string(t.offset) + ") reaches element " +
                             std::to_string(last) + " of a storage of " + std::to_string(s.numel));
  Tensor out = Tensor::empty(shape, is_long ? DType::i64 : DType::f32);
  std::vector<int64_t> idx(t.sizes.size(), 0);
  for (int64_t i = 0; i < numel; ++i) {
    int64_t at = t.offset;
    for (size_t d = 0; d < idx.size(); ++d) at += idx[d] * t.strides[d];
    const char* p = bytes.data() + static_cast<size_t>(at) * esize;
    if (is_long) out.data<int64_t>()[i] = load<int64_t>(p);
    else out.data<float>()[i] = static_cast<float>(element(p, type));
    for (size_t d = idx.size(); d-- > 0;) {  // row-major increment
      if (++idx[d] < t.sizes[d]) break;
      idx[d] = 0;
    }
  }
  return out;
}

NamedTensors TorchCheckpoint::state_dict(const PyValue& v, const std::string& what) const {
  NamedTensors out;
  if (is_module(v)) {
    visit_module(v, "", 0, out);
  } else if (v.is(PyKind::dict)) {
    for (const auto& [k, t] : v.entries)
      if (t->is(PyKind::tensor)) {
        if (!k->is(PyKind::string)) throw std::runtime_error(path() + ": " + what + ": a tensor under a non-string key");
        out.emplace_back(k->text, tensor(*t, k->text));
      }
  } else {
    throw std::runtime_error(path() + ": " + what + " is a " + v.describe() + ", not a module or a state dict");
  }
  return out;
}

void TorchCheckpoint::visit_module(const PyValue& m, const std::string& prefix, int depth, NamedTensors& out) const {
  if (depth > kMaxModuleDepth)
    throw std::runtime_error(path() + ": module tree deeper than " + std::to_string(kMaxModuleDepth) + " at '" + prefix + "'");
  const PyValue* skip = m.attr("_non_persistent_buffers_set");
  auto persistent = [&](const std::string& name) {
    if (skip && skip->is(PyKind::set))
      for (const PyValue* s : skip->items)
        if (s->is(PyKind::string) && s->text == name) return false;
    return true;
  };
  for (const char* group : {"_parameters", "_buffers"}) {
    const PyValue* d = m.attr(group);
    if (!d) continue;
    if (!d->is(PyKind::dict)) throw std::runtime_error(path() + ": module '" + prefix + "' has a " + d->describe() + " as " + group);
    for (const auto& [k, t] : d->entries) {
      if (!k->is(PyKind::string) || t->is(PyKind::none)) continue;
      if (!t->is(PyKind::tensor))
        throw std::runtime_error(path() + ": " + prefix + k->text + " is a " + t->describe() + ", not a tensor");
      if (std::string(group) == "_buffers" && !persistent(k->text)) continue;
      out.emplace_back(prefix + k->text, tensor(*t, prefix + k->text));
    }
  }
  const PyValue* mods = m.attr("_modules");
  if (!mods || !mods->is(PyKind::dict)) return;
  for (const auto& [k, child] : mods->entries) {
    if (!k->is(PyKind::string) || child->is(PyKind::none)) continue;
    if (!is_module(*child))
      throw std::runtime_error(path() + ": submodule '" + prefix + k->text + "' is a " + child->describe());
    visit_module(*child, prefix + k->text + ".", depth + 1, out);
  }
}

}  // namespace auxft::nn
