// The allow-list of nn/torch_pickle.h: what each global a torch checkpoint
// may name stands for in the restricted unpickler. Anything not listed is
// refused at GLOBAL time.
#pragma once

#include <string>

namespace auxft::nn {

enum class GlobalRole {
  refused,
  ordered_dict,        // collections.OrderedDict: REDUCE -> dict
  rebuild_tensor,      // torch._utils._rebuild_tensor(_v2): REDUCE -> tensor record
  rebuild_parameter,   // torch._utils._rebuild_parameter(_with_state): REDUCE -> its tensor
  rebuild_from_type,   // torch._tensor._rebuild_from_type(_v2): REDUCE -> its func applied to its args
  reconstructor,       // copyreg._reconstructor(cls, object, None): REDUCE -> record of cls
  object_base,         // builtins.object (the second argument of _reconstructor)
  make_set,            // builtins.set / frozenset: REDUCE -> set
  torch_size,          // torch.Size: REDUCE -> tuple
  storage_class,       // torch.FloatStorage, ...: only inside a persistent id
  value,               // a name used as a value, never called: torch dtypes, torch.Tensor, Parameter
  data_class,          // a class rebuilt only as a data record: modules, namespaces, paths, numpy scalars
};

GlobalRole global_role(const std::string& module, const std::string& name);

// Bytes per element of an allowed storage class ("HalfStorage" -> 2); 0 if unknown.
int storage_element_size(const std::string& storage_class_name);

}  // namespace auxft::nn
