#include "train/flat_buffer.h"

#include <cstring>
#include <memory>

namespace auxft::train {
namespace {

constexpr size_t kAlign = 64;  // one cache line; the allocator's block alignment

size_t round_up(size_t n) { return (n + kAlign - 1) / kAlign * kAlign; }

}  // namespace

std::vector<Tensor> make_flat_views(const std::vector<FlatSpec>& specs) {
  std::vector<size_t> byte_offsets;
  size_t total = 0;
  for (const FlatSpec& s : specs) {
    byte_offsets.push_back(total);
    total += round_up(static_cast<size_t>(numel_of(s.shape)) * dtype_size(s.dtype));
  }
  auto storage = std::make_shared<Storage>(total);
  if (total > 0) std::memset(storage->data, 0, total);
  std::vector<Tensor> views;
  views.reserve(specs.size());
  for (size_t i = 0; i < specs.size(); ++i) {
    auto impl = std::make_shared<TensorImpl>();
    impl->storage = storage;
    // The aligned byte offset is a multiple of every dtype's size.
    impl->offset = static_cast<int64_t>(byte_offsets[i] / dtype_size(specs[i].dtype));
    impl->shape = specs[i].shape;
    impl->strides = contiguous_strides(specs[i].shape);
    impl->dtype = specs[i].dtype;
    views.emplace_back(std::move(impl));
  }
  return views;
}

}  // namespace auxft::train
