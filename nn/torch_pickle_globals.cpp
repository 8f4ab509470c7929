#include "nn/torch_pickle_globals.h"

#include <map>
#include <set>
#include <utility>

#include "nn/torch_pickle.h"

namespace auxft::nn {
namespace {

bool starts_with(const std::string& s, const char* p) { return s.rfind(p, 0) == 0; }

const std::map<std::string, int>& storage_sizes() {
  static const std::map<std::string, int> m{
      {"FloatStorage", 4}, {"DoubleStorage", 8}, {"HalfStorage", 2}, {"BFloat16Storage", 2},
      {"LongStorage", 8},  {"IntStorage", 4},    {"ShortStorage", 2}, {"CharStorage", 1},
      {"ByteStorage", 1},  {"BoolStorage", 1},   {"UntypedStorage", 1}};
  return m;
}

const std::map<std::pair<std::string, std::string>, GlobalRole>& exact_names() {
  using R = GlobalRole;
  static const std::map<std::pair<std::string, std::string>, GlobalRole> m{
      {{"collections", "OrderedDict"}, R::ordered_dict},
      {{"torch._utils", "_rebuild_tensor_v2"}, R::rebuild_tensor},
      {{"torch._utils", "_rebuild_tensor"}, R::rebuild_tensor},
      {{"torch._utils", "_rebuild_parameter"}, R::rebuild_parameter},
      {{"torch._utils", "_rebuild_parameter_with_state"}, R::rebuild_parameter},
      {{"torch._tensor", "_rebuild_from_type_v2"}, R::rebuild_from_type},
      {{"torch._tensor", "_rebuild_from_type"}, R::rebuild_from_type},
      {{"copyreg", "_reconstructor"}, R::reconstructor},
      {{"copy_reg", "_reconstructor"}, R::reconstructor},
      {{"builtins", "object"}, R::object_base},
      {{"__builtin__", "object"}, R::object_base},
      {{"builtins", "set"}, R::make_set},
      {{"__builtin__", "set"}, R::make_set},
      {{"builtins", "frozenset"}, R::make_set},
      {{"__builtin__", "frozenset"}, R::make_set},
      {{"torch", "Size"}, R::torch_size},
      {{"torch", "Tensor"}, R::value},
      {{"torch.nn.parameter", "Parameter"}, R::value},
      {{"torch", "device"}, R::data_class},
      // Training arguments and metrics of ultralytics checkpoints.
      {{"argparse", "Namespace"}, R::data_class},
      {{"types", "SimpleNamespace"}, R::data_class},
      {{"pathlib", "PosixPath"}, R::data_class},
      {{"pathlib", "WindowsPath"}, R::data_class},
      {{"pathlib", "PurePosixPath"}, R::data_class},
      {{"pathlib", "PureWindowsPath"}, R::data_class},
      {{"datetime", "datetime"}, R::data_class},
      {{"datetime", "date"}, R::data_class},
      {{"datetime", "timedelta"}, R::data_class},
      {{"_codecs", "encode"}, R::data_class},  // protocol 2's spelling of bytes: kept as a record
      {{"numpy.core.multiarray", "scalar"}, R::data_class},
      {{"numpy._core.multiarray", "scalar"}, R::data_class},
      {{"numpy.core.multiarray", "_reconstruct"}, R::data_class},
      {{"numpy._core.multiarray", "_reconstruct"}, R::data_class},
      {{"numpy", "dtype"}, R::data_class},
      {{"numpy", "ndarray"}, R::data_class},
  };
  return m;
}

const std::set<std::string>& torch_dtype_names() {
  static const std::set<std::string> s{"float16", "float32", "float64", "bfloat16", "half", "float", "double",
                                       "int64",   "int32",   "int16",   "int8",     "uint8", "bool", "long"};
  return s;
}

}  // namespace

GlobalRole global_role(const std::string& module, const std::string& name) {
  const auto it = exact_names().find({module, name});
  if (it != exact_names().end()) return it->second;
  if (module == "torch" && storage_sizes().count(name)) return GlobalRole::storage_class;
  if (module == "torch" && torch_dtype_names().count(name)) return GlobalRole::value;
  // Module trees: classes only (a capitalised name), never a function of those packages.
  const bool class_name = !name.empty() && name[0] >= 'A' && name[0] <= 'Z';
  if (class_name && (starts_with(module, "torch.nn.modules.") || module == "ultralytics" ||
                     starts_with(module, "ultralytics.")))
    return GlobalRole::data_class;
  return GlobalRole::refused;
}

int storage_element_size(const std::string& storage_class_name) {
  const auto it = storage_sizes().find(storage_class_name);
  return it == storage_sizes().end() ? 0 : it->second;
}

bool torch_pickle_global_allowed(const std::string& module, const std::string& name) {
  return global_role(module, name) != GlobalRole::refused;
}

}  // namespace auxft::nn
