// The stack machine of nn/torch_pickle.h. Opcode semantics follow CPython's
// Lib/pickle.py (_Unpickler.load_*), minus every call: REDUCE / NEWOBJ /
// BUILD go through apply() and build(), which only make records.
#include "nn/torch_pickle.h"

#include <bit>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <unordered_map>

#include "nn/torch_pickle_globals.h"
#include "nn/torch_pickle_machine.h"

namespace auxft::nn {

const PyValue* PyValue::get(std::string_view key) const {
  for (const auto& [k, v] : entries)
    if (k->is(PyKind::string) && k->text == key) return v;
  return nullptr;
}

const PyValue* PyValue::attr(std::string_view name) const {
  if (!state) return nullptr;
  if (state->is(PyKind::dict)) return state->get(name);
  // (dict, slots) state tuples
  if (state->is(PyKind::tuple) && !state->items.empty() && state->items[0]->is(PyKind::dict))
    return state->items[0]->get(name);
  return nullptr;
}

std::string PyValue::describe() const {
  static const char* const names[] = {"None", "bool", "int", "float", "str", "bytes", "tuple", "list", "dict",
                                      "set", "global", "object", "storage", "tensor"};
  std::string s = names[static_cast<int>(kind)];
  if (kind == PyKind::global) s += " " + text;
  if (kind == PyKind::object && cls) s += " " + cls->text;
  return s;
}

Pickle unpickle(std::string_view bytes, const std::string& where) {
  Pickle p;
  pickle_detail::Machine m(bytes, where, p);
  p.root = m.run();
  return p;
}

}  // namespace auxft::nn

namespace auxft::nn::pickle_detail {
namespace {

const char* opcode_name(unsigned char op) {
  switch (op) {
    case 0x80: return "PROTO";          case 0x95: return "FRAME";        case '.': return "STOP";
    case '(': return "MARK";            case '0': return "POP";           case '1': return "POP_MARK";
    case '2': return "DUP";             case 'N': return "NONE";          case 0x88: return "NEWTRUE";
    case 0x89: return "NEWFALSE";       case 'J': return "BININT";        case 'K': return "BININT1";
    case 'M': return "BININT2";         case 0x8a: return "LONG1";        case 0x8b: return "LONG4";
    case 'G': return "BINFLOAT";        case 'X': return "BINUNICODE";    case 0x8c: return "SHORT_BINUNICODE";
    case 0x8d: return "BINUNICODE8";    case 'T': return "BINSTRING";     case 'U': return "SHORT_BINSTRING";
    case 'B': return "BINBYTES";        case 'C': return "SHORT_BINBYTES"; case 0x8e: return "BINBYTES8";
    case 0x96: return "BYTEARRAY8";     case ')': return "EMPTY_TUPLE";   case 't': return "TUPLE";
    case 0x85: return "TUPLE1";         case 0x86: return "TUPLE2";       case 0x87: return "TUPLE3";
    case ']': return "EMPTY_LIST";      case 'l': return "LIST";          case 'a': return "APPEND";
    case 'e': return "APPENDS";         case '}': return "EMPTY_DICT";    case 'd': return "DICT";
    case 's': return "SETITEM";         case 'u': return "SETITEMS";      case 0x8f: return "EMPTY_SET";
    case 0x90: return "ADDITEMS";       case 0x91: return "FROZENSET";    case 'q': return "BINPUT";
    case 'r': return "LONG_BINPUT";     case 0x94: return "MEMOIZE";      case 'h': return "BINGET";
    case 'j': return "LONG_BINGET";     case 'c': return "GLOBAL";        case 0x93: return "STACK_GLOBAL";
    case 'R': return "REDUCE";          case 0x81: return "NEWOBJ";       case 0x92: return "NEWOBJ_EX";
    case 'b': return "BUILD";           case 'Q': return "BINPERSID";
    // Known but refused: text forms of protocol 0, calls by INST/OBJ, extension registry, buffers.
    case 'I': return "INT";             case 'L': return "LONG";          case 'F': return "FLOAT";
    case 'S': return "STRING";          case 'V': return "UNICODE";       case 'p': return "PUT";
    case 'g': return "GET";             case 'P': return "PERSID";        case 'i': return "INST";
    case 'o': return "OBJ";             case 0x82: return "EXT1";         case 0x83: return "EXT2";
    case 0x84: return "EXT4";           case 0x97: return "NEXT_BUFFER";  case 0x98: return "READONLY_BUFFER";
    default: return nullptr;
  }
}

}  // namespace

const PyValue* Machine::run() {
  while (true) {
    op_at_ = pos_;
    op_name_ = "opcode";
    if (pos_ >= in_.size()) fail("the pickle ends without STOP (truncated)");
    const auto op = static_cast<unsigned char>(in_[pos_++]);
    const char* name = opcode_name(op);
    char hex[8];
    std::snprintf(hex, sizeof hex, "0x%02x", op);
    op_name_ = name ? std::string(name) : std::string("opcode ") + hex;
    if (!name) fail("not a pickle opcode (corrupt or not a pickle)");
    if (!step(op)) return result_;
  }
}

// One opcode; false after STOP.
bool Machine::step(unsigned char op) {
  switch (op) {
    case 0x80: {
      const uint64_t proto = le(1);
      if (proto > 5) fail("protocol " + std::to_string(proto) + " is newer than 5");
      return true;
    }
    case 0x95: le(8); return true;  // FRAME: a length hint only
    case '.':
      result_ = pop();
      return false;
    case '(':
      if (marks_.size() >= kMaxMarks) fail("more than " + std::to_string(kMaxMarks) + " nested MARKs");
      marks_.push_back(stack_.size());
      return true;
    case '0': pop(); return true;
    case '1': pop_mark(); return true;
    case '2': push(top()); return true;
    case 'N': push(make(PyKind::none)); return true;
    case 0x88: case 0x89: {
      PyValue* b = make(PyKind::boolean);
      b->boolean = op == 0x88;
      push(b);
      return true;
    }
    case 'J': push(integer(static_cast<int32_t>(static_cast<uint32_t>(le(4))))); return true;
    case 'K': push(integer(static_cast<int64_t>(le(1)))); return true;
    case 'M': push(integer(static_cast<int64_t>(le(2)))); return true;
    case 0x8a: push(long_integer(le(1))); return true;
    case 0x8b: push(long_integer(le(4))); return true;
    case 'G': {
      need(8);
      uint64_t bits = 0;  // big-endian IEEE 754
      for (int i = 0; i < 8; ++i) bits = (bits << 8) | static_cast<unsigned char>(in_[pos_++]);
      PyValue* f = make(PyKind::floating);
      f->floating = std::bit_cast<double>(bits);
      push(f);
      return true;
    }
    case 'X': push(text(PyKind::string, le(4))); return true;
    case 0x8c: push(text(PyKind::string, le(1))); return true;
    case 0x8d: push(text(PyKind::string, le(8))); return true;
    case 'T': {
      const auto n = static_cast<int32_t>(static_cast<uint32_t>(le(4)));
      if (n < 0) fail("negative length");
      push(text(PyKind::string, static_cast<uint64_t>(n)));
      return true;
    }
    case 'U': push(text(PyKind::string, le(1))); return true;
    case 'B': push(text(PyKind::bytes, le(4))); return true;
    case 'C': push(text(PyKind::bytes, le(1))); return true;
    case 0x8e: case 0x96: push(text(PyKind::bytes, le(8))); return true;
    case ')': push(make(PyKind::tuple)); return true;
    case 't': push(sequence(PyKind::tuple, pop_mark())); return true;
    case 0x85: case 0x86: case 0x87: {
      std::vector<PyValue*> items(static_cast<size_t>(op - 0x84));
      for (size_t i = items.size(); i-- > 0;) items[i] = pop();
      push(sequence(PyKind::tuple, items));
      return true;
    }
    case ']': push(make(PyKind::list)); return true;
    case 'l': push(sequence(PyKind::list, pop_mark())); return true;
    case 'a': {
      PyValue* v = pop();
      append_items(top(), {v});
      return true;
    }
    case 'e': {
      const std::vector<PyValue*> items = pop_mark();
      append_items(top(), items);
      return true;
    }
    case '}': push(make(PyKind::dict)); return true;
    case 'd': {
      const std::vector<PyValue*> kv = pop_mark();
      PyValue* d = make(PyKind::dict);
      set_items(d, kv);
      push(d);
      return true;
    }
    case 's': {
      PyValue* v = pop();
      PyValue* k = pop();
      set_items(top(), {k, v});
      return true;
    }
    case 'u': {
      const std::vector<PyValue*> kv = pop_mark();
      set_items(top(), kv);
      return true;
    }
    case 0x8f: push(make(PyKind::set)); return true;
    case 0x90: {
      const std::vector<PyValue*> items = pop_mark();
      PyValue* s = top();
      if (!s->is(PyKind::set)) fail("adds items to a " + s->describe() + ", not a set");
      s->items.insert(s->items.end(), items.begin(), items.end());
      return true;
    }
    case 0x91: push(sequence(PyKind::set, pop_mark())); return true;
    case 'q': memo_put(le(1)); return true;
    case 'r': memo_put(le(4)); return true;
    case 0x94: memo_put(memo_.size()); return true;
    case 'h': push(memo_get(le(1))); return true;
    case 'j': push(memo_get(le(4))); return true;
    case 'c': {
      const std::string module = line();
      push(global(module, line()));
      return true;
    }
    case 0x93: {
      PyValue* name = pop();
      PyValue* module = pop();
      if (!name->is(PyKind::string) || !module->is(PyKind::string)) fail("module and name must be strings");
      push(global(module->text, name->text));
      return true;
    }
    case 'R': {
      PyValue* args = pop();
      PyValue* callable = pop();
      push(apply(callable, args));
      return true;
    }
    case 0x81: {
      PyValue* args = pop();
      PyValue* cls = pop();
      push(object_of(cls, args));
      return true;
    }
    case 0x92: {
      pop();  // keyword arguments: kept out of the record, as no class here takes any
      PyValue* args = pop();
      PyValue* cls = pop();
      push(object_of(cls, args));
      return true;
    }
    case 'b': {
      PyValue* state = pop();
      build(top(), state);
      return true;
    }
    case 'Q': push(persistent(pop())); return true;
    default:
      fail("refused: torch.save never writes this opcode (protocol-0 text forms, INST/OBJ calls, extension codes "
           "and out-of-band buffers are not read)");
  }
}

PyValue* Machine::long_integer(uint64_t n) {
  if (n > 8) fail("an integer of " + std::to_string(n) + " bytes is wider than 64 bits");
  const std::string b = take(n);
  uint64_t v = 0;
  for (size_t i = b.size(); i-- > 0;) v = (v << 8) | static_cast<unsigned char>(b[i]);
  if (n > 0 && n < 8 && (static_cast<unsigned char>(b.back()) & 0x80)) v |= ~uint64_t{0} << (8 * n);  // sign-extend
  return integer(static_cast<int64_t>(v));
}

}  // namespace auxft::nn::pickle_detail
