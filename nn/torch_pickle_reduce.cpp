// The calls of the restricted unpickler (nn/torch_pickle.h): GLOBAL's
// allow-list check, and what REDUCE / NEWOBJ / BUILD / BINPERSID make of
// their arguments. Nothing here calls anything: each result is a record.
#include <string>
#include <vector>

#include "nn/torch_pickle_globals.h"
#include "nn/torch_pickle_machine.h"

namespace auxft::nn::pickle_detail {
namespace {

std::string split_module(const std::string& dotted) { return dotted.substr(0, dotted.rfind('.')); }
std::string split_name(const std::string& dotted) { return dotted.substr(dotted.rfind('.') + 1); }

GlobalRole role_of(const PyValue* g) {
  return g->is(PyKind::global) ? global_role(split_module(g->text), split_name(g->text)) : GlobalRole::refused;
}

bool same_key(const PyValue* a, const PyValue* b) {
  if (a->kind != b->kind) return false;
  if (a->is(PyKind::string)) return a->text == b->text;
  if (a->is(PyKind::integer)) return a->integer == b->integer;
  return a == b;
}

}  // namespace

PyValue* Machine::global(const std::string& module, const std::string& name) {
  if (global_role(module, name) == GlobalRole::refused)
    fail("global '" + module + "." + name +
         "' refused: not on the allow-list of names that PyTorch / ultralytics checkpoints use (Python's pickle "
         "would import and could call it; this reader never runs code from a file)");
  PyValue* g = make(PyKind::global);
  g->text = module + "." + name;
  return g;
}

void Machine::set_items(PyValue* target, const std::vector<PyValue*>& kv) {
  if (kv.size() % 2) fail("an odd number of items for key/value pairs");
  // Dict subclasses rebuilt as records (e.g. a module class deriving from dict) keep their items too.
  if (!target->is(PyKind::dict) && !target->is(PyKind::object)) fail("sets items on a " + target->describe());
  // Python keeps the last value of a repeated key; the scan for it is skipped on
  // large dicts (state dicts have a few hundred keys) so a crafted pickle stays linear.
  for (size_t i = 0; i < kv.size(); i += 2) {
    bool replaced = false;
    if (target->entries.size() < 4096)
      for (auto& [k, v] : target->entries)
        if (same_key(k, kv[i])) {
          v = kv[i + 1];
          replaced = true;
          break;
        }
    if (!replaced) target->entries.emplace_back(kv[i], kv[i + 1]);
  }
}

void Machine::append_items(PyValue* target, const std::vector<PyValue*>& items) {
  if (!target->is(PyKind::list) && !target->is(PyKind::object)) fail("appends to a " + target->describe());
  target->items.insert(target->items.end(), items.begin(), items.end());
}

PyValue* Machine::apply(const PyValue* callable, const PyValue* args) {
  if (!args->is(PyKind::tuple)) fail("the arguments are a " + args->describe() + ", not a tuple");
  const auto& a = args->items;
  switch (role_of(callable)) {
    case GlobalRole::ordered_dict: {
      PyValue* d = make(PyKind::dict);
      if (!a.empty()) {  // OrderedDict([(k, v), ...])
        if (a.size() != 1 || !a[0]->is(PyKind::list)) fail("OrderedDict takes one list of pairs here");
        std::vector<PyValue*> kv;
        for (const PyValue* p : a[0]->items) {
          if (!p->is(PyKind::tuple) || p->items.size() != 2) fail("OrderedDict pair is a " + p->describe());
          kv.push_back(const_cast<PyValue*>(p->items[0]));
          kv.push_back(const_cast<PyValue*>(p->items[1]));
        }
        set_items(d, kv);
      }
      return d;
    }
    case GlobalRole::rebuild_tensor: return rebuild_tensor(args);
    case GlobalRole::rebuild_parameter:
      if (a.empty() || !a[0]->is(PyKind::tensor)) fail(callable->text + " expects a tensor first");
      return const_cast<PyValue*>(a[0]);
    case GlobalRole::rebuild_from_type: {  // (func, new_type, func_args, state)
      if (a.size() < 3) fail(callable->text + " takes (func, type, args, state)");
      return apply(a[0], a[2]);
    }
    case GlobalRole::reconstructor:  // copyreg._reconstructor(cls, object, None)
      if (a.size() != 3 || role_of(a[1]) != GlobalRole::object_base || !a[2]->is(PyKind::none))
        fail("copyreg._reconstructor is accepted only as (class, object, None)");
      return object_of(a[0], make(PyKind::tuple));
    case GlobalRole::make_set: {
      PyValue* s = make(PyKind::set);
      if (a.size() == 1 && (a[0]->is(PyKind::list) || a[0]->is(PyKind::tuple))) s->items = a[0]->items;
      else if (!a.empty()) fail(callable->text + " takes one list");
      return s;
    }
    case GlobalRole::torch_size: {
      if (a.size() != 1 || !a[0]->is(PyKind::tuple)) fail("torch.Size takes one tuple");
      return const_cast<PyValue*>(a[0]);
    }
    case GlobalRole::data_class: return object_of(callable, args);
    default:
      fail("calling " + callable->describe() +
           " refused: only tensor rebuilds, OrderedDict, set, torch.Size and the classes of module trees are "
           "rebuilt (as data, never called)");
  }
}

PyValue* Machine::rebuild_tensor(const PyValue* args) {
  // _rebuild_tensor_v2(storage, offset, size, stride, requires_grad, backward_hooks[, metadata])
  const auto& a = args->items;
  if (a.size() < 4 || !a[0]->is(PyKind::storage) || !a[1]->is(PyKind::integer))
    fail("a tensor rebuild takes (storage, offset, size, stride, ...)");
  PyValue* t = make(PyKind::tensor);
  t->storage = a[0];
  t->offset = a[1]->integer;
  for (int i : {2, 3}) {
    if (!a[i]->is(PyKind::tuple)) fail("tensor size/stride is a " + a[i]->describe());
    for (const PyValue* v : a[i]->items) {
      if (!v->is(PyKind::integer) || v->integer < 0) fail("tensor size/stride holds a " + v->describe() + " < 0");
      (i == 2 ? t->sizes : t->strides).push_back(v->integer);
    }
  }
  if (t->sizes.size() != t->strides.size())
    fail("tensor size has " + std::to_string(t->sizes.size()) + " dims, stride " + std::to_string(t->strides.size()));
  if (t->offset < 0) fail("negative storage offset " + std::to_string(t->offset));
  return t;
}

PyValue* Machine::object_of(const PyValue* cls, const PyValue* args) {
  const GlobalRole r = role_of(cls);
  if (r == GlobalRole::ordered_dict || r == GlobalRole::make_set) return apply(cls, args);
  if (r != GlobalRole::data_class)
    fail("instantiating " + cls->describe() + " refused: only the classes of module trees and training "
         "arguments are rebuilt (as data records)");
  if (!args->is(PyKind::tuple)) fail("the arguments are a " + args->describe() + ", not a tuple");
  PyValue* o = make(PyKind::object);
  o->cls = cls;
  o->items = args->items;
  return o;
}

PyValue* Machine::persistent(const PyValue* pid) {
  // ('storage', torch.<Type>Storage, key, location, numel)
  const auto& a = pid->items;
  if (!pid->is(PyKind::tuple) || a.size() != 5 || !a[0]->is(PyKind::string) || a[0]->text != "storage" ||
      role_of(a[1]) != GlobalRole::storage_class || !a[2]->is(PyKind::string) || !a[4]->is(PyKind::integer) ||
      a[4]->integer < 0)
    fail("a persistent id other than ('storage', <storage class>, key, location, numel): " + pid->describe());
  PyValue* s = make(PyKind::storage);
  s->storage_type = a[1]->text;
  s->text = a[2]->text;
  s->numel = a[4]->integer;
  return s;
}

void Machine::build(PyValue* target, const PyValue* state) {
  if (target->is(PyKind::object)) {
    target->state = state;
    return;
  }
  if (target->is(PyKind::tensor)) return;  // Python attributes of a tensor: not needed
  if (target->is(PyKind::dict) && state->is(PyKind::dict)) {  // an OrderedDict subclass' attributes
    return;
  }
  fail("BUILD on a " + target->describe());
}

}  // namespace auxft::nn::pickle_detail
