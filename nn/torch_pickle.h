// A restricted unpickler for the data.pkl of torch.save files. It EXECUTES
// NOTHING: it runs the pickle stack machine over symbolic values.
//   - GLOBAL / STACK_GLOBAL yield a reference to a name, and only names on the
//     allow-list are accepted (torch's tensor/parameter rebuild functions and
//     storage classes, collections.OrderedDict, copyreg._reconstructor,
//     builtins object/set/frozenset, torch.Size, torch dtypes and devices,
//     the namespace/path/numpy-scalar classes found in training arguments, and
//     any class under torch.nn.modules.* or ultralytics.*); everything else
//     (os.system, posix.system, builtins.eval/exec/getattr/__import__,
//     subprocess.Popen, ...) is refused right there.
//   - REDUCE / NEWOBJ of a rebuild function builds a tensor record (storage
//     reference + offset, sizes, strides); of OrderedDict / set a container;
//     of an allowed class a data record (class name, arguments, and the state
//     BUILD gives it: a module's __dict__ with _parameters, _buffers,
//     _modules). No constructor is ever called.
//   - BINPERSID of ('storage', <storage class>, key, location, numel) yields a
//     storage reference; the bytes stay in the archive.
// Opcodes: the binary ones of protocols 1-5 that pickle.dumps emits; text
// protocol-0 forms, INST/OBJ, extension codes and out-of-band buffers are
// refused. Bounds: a string or byte run never exceeds what is left of the
// input, integers wider than 64 bits are refused, the stack, the mark stack
// and the memo are capped. Every refusal or defect throws
// std::runtime_error("<where>: byte <offset>: <opcode>: <what>").
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace auxft::nn {

enum class PyKind { none, boolean, integer, floating, string, bytes, tuple, list, dict, set, global, object,
                    storage, tensor };

// One symbolic value. Values live in the arena of their Pickle and refer to
// each other by pointer, so shared and cyclic references (the memo) are cheap
// and destruction is flat.
struct PyValue {
  PyKind kind = PyKind::none;
  bool boolean = false;
  int64_t integer = 0;
  double floating = 0;
  std::string text;                // string / bytes; global: "module.name"; storage: the key
  std::vector<const PyValue*> items;  // tuple, list, set; object: its arguments
  std::vector<std::pair<const PyValue*, const PyValue*>> entries;  // dict, in insertion order
  const PyValue* cls = nullptr;    // object: its class (a global)
  const PyValue* state = nullptr;  // object: what BUILD gave it (usually a dict: the __dict__)
  // storage: element type ("torch.HalfStorage") and element count; tensor: its storage and view
  std::string storage_type;
  int64_t numel = 0;
  const PyValue* storage = nullptr;
  int64_t offset = 0;
  std::vector<int64_t> sizes, strides;

  bool is(PyKind k) const { return kind == k; }
  // dict lookup by string key (nullptr when absent or not a dict).
  const PyValue* get(std::string_view key) const;
  // The object's __dict__ entry (state dict or state tuple's first dict), nullptr when absent.
  const PyValue* attr(std::string_view name) const;
  std::string describe() const;  // "dict", "object ultralytics.nn.tasks.DetectionModel", ...
};

struct Pickle {
  std::deque<PyValue> arena;
  const PyValue* root = nullptr;
};

// Runs the restricted machine over `bytes`; `where` names the input in errors.
Pickle unpickle(std::string_view bytes, const std::string& where);

// Whether a global may appear in a torch checkpoint (the allow-list above).
bool torch_pickle_global_allowed(const std::string& module, const std::string& name);

}  // namespace auxft::nn
