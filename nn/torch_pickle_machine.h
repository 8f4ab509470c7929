// The stack machine behind nn/torch_pickle.h (private to nn/torch_pickle*.cpp):
// the input cursor, stack, mark stack and memo, and the record builders.
// Opcode semantics follow CPython's Lib/pickle.py (_Unpickler.load_*), minus
// every call: REDUCE / NEWOBJ / BUILD go through apply() and build(), which
// only make records.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "nn/torch_pickle.h"

namespace auxft::nn::pickle_detail {

constexpr size_t kMaxStack = size_t{1} << 22, kMaxMarks = size_t{1} << 16, kMaxMemo = size_t{1} << 22;

class Machine {
 public:
  Machine(std::string_view in, const std::string& where, Pickle& out) : in_(in), where_(where), out_(out) {}
  const PyValue* run();

 private:
  // --- input ---
  uint64_t le(int n) {
    need(static_cast<uint64_t>(n));
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(in_[pos_ + static_cast<size_t>(i)]);
    pos_ += static_cast<size_t>(n);
    return v;
  }
  void need(uint64_t n) {
    if (n > in_.size() - pos_)
      fail("needs " + std::to_string(n) + " more bytes, " + std::to_string(in_.size() - pos_) +
           " left (truncated or corrupt pickle)");
  }
  std::string take(uint64_t n) {
    need(n);
    std::string s(in_.substr(pos_, static_cast<size_t>(n)));
    pos_ += static_cast<size_t>(n);
    return s;
  }
  std::string line() {
    const size_t nl = in_.find('\n', pos_);
    if (nl == std::string_view::npos) fail("no end of line (truncated pickle)");
    std::string s(in_.substr(pos_, nl - pos_));
    pos_ = nl + 1;
    return s;
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error(where_ + ": byte " + std::to_string(op_at_) + ": " + op_name_ + ": " + what);
  }

  // --- values ---
  PyValue* make(PyKind k) {
    out_.arena.emplace_back();
    out_.arena.back().kind = k;
    return &out_.arena.back();
  }
  void push(PyValue* v) {
    if (stack_.size() >= kMaxStack) fail("stack deeper than " + std::to_string(kMaxStack));
    stack_.push_back(v);
  }
  PyValue* pop() {
    if (stack_.size() <= (marks_.empty() ? 0 : marks_.back())) fail("stack underflow");
    PyValue* v = stack_.back();
    stack_.pop_back();
    return v;
  }
  PyValue* top() {
    if (stack_.empty()) fail("stack underflow");
    return stack_.back();
  }
  std::vector<PyValue*> pop_mark() {
    if (marks_.empty()) fail("no MARK on the stack");
    const size_t m = marks_.back();
    marks_.pop_back();
    std::vector<PyValue*> v(stack_.begin() + static_cast<std::ptrdiff_t>(m), stack_.end());
    stack_.resize(m);
    return v;
  }
  void memo_put(uint64_t index) {
    if (memo_.size() >= kMaxMemo && !memo_.count(index)) fail("memo larger than " + std::to_string(kMaxMemo));
    memo_[index] = top();
  }
  PyValue* memo_get(uint64_t index) {
    const auto it = memo_.find(index);
    if (it == memo_.end()) fail("memo index " + std::to_string(index) + " was never stored");
    return it->second;
  }
  PyValue* integer(int64_t v) {
    PyValue* p = make(PyKind::integer);
    p->integer = v;
    return p;
  }
  PyValue* text(PyKind k, uint64_t n) {
    PyValue* p = make(k);
    p->text = take(n);
    return p;
  }
  PyValue* sequence(PyKind k, const std::vector<PyValue*>& items) {
    PyValue* p = make(k);
    p->items.assign(items.begin(), items.end());
    return p;
  }
  PyValue* long_integer(uint64_t n);
  PyValue* global(const std::string& module, const std::string& name);
  void set_items(PyValue* target, const std::vector<PyValue*>& kv);
  void append_items(PyValue* target, const std::vector<PyValue*>& items);
  PyValue* apply(const PyValue* callable, const PyValue* args);
  PyValue* rebuild_tensor(const PyValue* args);
  PyValue* object_of(const PyValue* cls, const PyValue* args);
  PyValue* persistent(const PyValue* pid);
  void build(PyValue* target, const PyValue* state);
  bool step(unsigned char op);

  std::string_view in_;
  const std::string& where_;
  Pickle& out_;
  size_t pos_ = 0, op_at_ = 0;
  std::string op_name_ = "start";
  std::vector<PyValue*> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, PyValue*> memo_;
  const PyValue* result_ = nullptr;
};

}  // namespace auxft::nn::pickle_detail
