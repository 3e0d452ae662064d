#pragma once
// Typed records at the C++/Python boundary: a C++ struct bound as a Python
// class whose fields are declared once, here, with their Python type.
//
//   Fields<TrackerOptions>(m, "TrackerOptions", "doc", Policy::options("tracker option"))
//       .field("history_s", &TrackerOptions::history_s, "s, how late a CAMERA frame may be")
//       ...
//       .finish();
//
// Each field becomes a property typed in the generated stub (its Codec names
// the Python type), and the same list gives, with no second listing:
//   * __init__(*args, **kwargs): positional arguments in declaration order,
//     keywords by name; an unknown name is a ValueError that lists the known ones;
//   * from_dict() / the dict overloads of the functions that take the record,
//     with nested records and lists of records (the simulator's configuration);
//   * fields (a class attribute: the names), to_dict() (plain Python values),
//     copy(), ==, repr, and read access by name (rec["name"], "name" in rec,
//     keys()), so code that read the former dicts keeps working.
// Every value is converted by its Codec with one sentence naming the field
// ("config.slots must be an integer, got float."), raised as ValueError.
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "bindings.hpp"
#include "numpy_convert.hpp"
#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack::py_bind {

/// How a record names its fields in messages, and how strict numbers are.
struct Policy {
  std::string where;          // "config", or the noun of an option: "tracker option"
  bool quoted = false;        // "tracker option 'x'" (true) or "config.x" (false)
  bool finite = false;        // numbers must be finite
  bool numeric_flags = false;  // flags also take the numbers 1 and 0 (command lines pass numbers)

  static Policy keys(std::string where) { return {std::move(where), false, false, false}; }
  static Policy options(std::string noun) { return {std::move(noun), true, true, true}; }

  /// The label of one field in a message.
  std::string label(const std::string& at, const std::string& key) const {
    return quoted ? at + " '" + key + "'" : at + "." + key;
  }
  std::string unknown(const std::string& at, const std::string& key, const std::string& known) const {
    return quoted ? "unknown " + at + " '" + key + "' (known: " + known + ")."
                  : at + ": unknown key '" + key + "' (known keys: " + known + ").";
  }
};

inline std::string type_name(const py::handle& h) { return py::str(py::type::handle_of(h).attr("__name__")); }

/// What a codec is told about the value it converts.
struct Slot {
  std::string label;  // "config.slots", "tracker option 'gate_chi2'"
  const Policy* policy;
};

// --- Codecs: one C++ field type <-> Python -----------------------------------------

template <class M, class = void>
struct Codec;

struct RealCodec {
  static constexpr auto name = py::detail::const_name("float");
  static double from(const py::handle& v, const Slot& s) {
    const bool number = py::isinstance<py::float_>(v) || py::isinstance<py::int_>(v) ||
                        (py::hasattr(v, "__float__") && !py::isinstance<py::str>(v) && !py::isinstance<py::sequence>(v));
    if (!number || (!s.policy->quoted && py::isinstance<py::bool_>(v)))
      throw Error(s.label + " must be a number, got " + type_name(v) + ".");
    const double x = py::reinterpret_borrow<py::object>(v).attr("__float__")().cast<double>();
    if (s.policy->finite && !std::isfinite(x)) throw Error(s.label + " must be finite.");
    return x;
  }
  static py::object to(double x) { return py::float_(x); }
};
template <>
struct Codec<double> : RealCodec {};

/// Integers in [lo, hi] (by default the type's range): int or an integer-like
/// object (numpy.int64), never a bool or a float.
template <class Int, long long lo = std::numeric_limits<Int>::min(),
          unsigned long long hi = std::numeric_limits<Int>::max()>
struct IntCodec {
  static constexpr auto name = py::detail::const_name("int");
  static Int from(const py::handle& v, const Slot& s) {
    if (py::isinstance<py::bool_>(v) || py::isinstance<py::float_>(v) || !py::hasattr(v, "__index__"))
      throw Error(s.label + " must be an integer, got " + type_name(v) + ".");
    const py::int_ i = py::module_::import("operator").attr("index")(v);
    if (i < py::int_(lo) || i > py::int_(hi)) {
      if (lo == 0 && i < py::int_(0)) throw Error(s.label + " must not be negative.");
      throw Error(s.label + " must be between " + std::to_string(lo) + " and " + std::to_string(hi) + ", got " +
                  std::string(py::str(i)) + ".");
    }
    return i.cast<Int>();
  }
  static py::object to(Int x) { return py::int_(x); }
};
template <class Int>
struct Codec<Int, std::enable_if_t<std::is_integral_v<Int> && !std::is_same_v<Int, bool>>> : IntCodec<Int> {};

template <>
struct Codec<bool> {
  static constexpr auto name = py::detail::const_name("bool");
  static bool from(const py::handle& v, const Slot& s) {
    if (py::isinstance<py::bool_>(v)) return v.cast<bool>();
    const bool numpy_bool = py::hasattr(v, "dtype") && py::hasattr(v, "ndim") &&
                            py::str(v.attr("dtype").attr("kind")).cast<std::string>() == "b" &&
                            v.attr("ndim").cast<int>() == 0;
    if (numpy_bool) return v.attr("__bool__")().cast<bool>();
    if (s.policy->numeric_flags && (py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v))) {
      const double x = v.cast<double>();
      if (x == 0.0 || x == 1.0) return x == 1.0;
    }
    throw Error(s.label + (s.policy->numeric_flags ? " must be True or False (1 or 0), got " + std::string(py::str(v))
                                                   : " must be true or false, got " + type_name(v)) +
                ".");
  }
  static py::object to(bool x) { return py::bool_(x); }
};

template <>
struct Codec<std::string> {
  static constexpr auto name = py::detail::const_name("str");
  static std::string from(const py::handle& v, const Slot& s) {
    if (!py::isinstance<py::str>(v)) throw Error(s.label + " must be a string, got " + type_name(v) + ".");
    return v.cast<std::string>();
  }
  static py::object to(const std::string& x) { return py::str(x); }
};

/// Fixed-size vectors (Vec3, VecC): a sequence or array of N finite numbers in,
/// a tuple out (a list in to_dict()).
template <int N>
struct Codec<Eigen::Matrix<double, N, 1>> {
  using V = Eigen::Matrix<double, N, 1>;
  static constexpr auto name = py::detail::io_name("collections.abc.Sequence[float]", "tuple[float, ...]");
  static V from(const py::handle& v, const Slot& s) {
    const std::vector<double> x = finite_numbers(v, s.label);
    if (x.size() != static_cast<std::size_t>(N))
      throw Error(s.label + " must have " + std::to_string(N) + " numbers, got " + std::to_string(x.size()) + ".");
    return Eigen::Map<const V>(x.data());
  }
  static py::object to(const V& x) {
    py::tuple t(N);
    for (int k = 0; k < N; ++k) t[static_cast<std::size_t>(k)] = py::float_(x[k]);
    return std::move(t);
  }
  static py::object plain(const V& x) { return py::list(to(x)); }
};

/// Quaternions, scalar last (x, y, z, w), normalised on the way in.
template <>
struct Codec<Quat> {
  static constexpr auto name = py::detail::io_name("collections.abc.Sequence[float]", "tuple[float, float, float, float]");
  static Quat from(const py::handle& v, const Slot& s) {
    const std::vector<double> x = finite_numbers(v, s.label);
    if (x.size() != 4)
      throw Error(s.label + " must be a quaternion (x, y, z, w), got " + std::to_string(x.size()) + " numbers.");
    const Quat q(x[3], x[0], x[1], x[2]);
    if (!(q.norm() > 1e-9)) throw Error(s.label + " must not be the zero quaternion.");
    return q.normalized();
  }
  static py::object to(const Quat& q) { return py::make_tuple(q.x(), q.y(), q.z(), q.w()); }
  static py::object plain(const Quat& q) { return py::list(to(q)); }
};

/// Fixed-length tuples (index pairs and triples): a sequence of N in, a tuple out.
template <class M, std::size_t N>
struct Codec<std::array<M, N>> {
  static constexpr auto name = py::detail::const_name("tuple[") + Codec<M>::name + py::detail::const_name(", ...]");
  static std::array<M, N> from(const py::handle& v, const Slot& s) {
    if (!py::isinstance<py::sequence>(v) || py::isinstance<py::str>(v) || py::len(v) != N)
      throw Error(s.label + " must be a sequence of " + std::to_string(N) + ".");
    std::array<M, N> out{};
    const auto seq = py::reinterpret_borrow<py::sequence>(v);
    for (std::size_t i = 0; i < N; ++i) out[i] = Codec<M>::from(seq[i], Slot{s.label + "[" + std::to_string(i) + "]", s.policy});
    return out;
  }
  static py::object to(const std::array<M, N>& x) {
    py::tuple t(N);
    for (std::size_t i = 0; i < N; ++i) t[i] = Codec<M>::to(x[i]);
    return std::move(t);
  }
  static py::object plain(const std::array<M, N>& x) { return py::list(to(x)); }
};

/// Absent (None: the engine's default) or a value.
template <class M>
struct Codec<std::optional<M>> {
  static constexpr auto name = Codec<M>::name + py::detail::const_name(" | None");
  static std::optional<M> from(const py::handle& v, const Slot& s) {
    if (v.is_none()) return std::nullopt;
    return Codec<M>::from(v, s);
  }
  static py::object to(const std::optional<M>& x) { return x ? Codec<M>::to(*x) : py::none(); }
  static py::object plain(const std::optional<M>& x);
};

template <class C, class M, class = void>
struct has_plain : std::false_type {};
template <class C, class M>
struct has_plain<C, M, std::void_t<decltype(C::plain(std::declval<const M&>()))>> : std::true_type {};

/// A value as to_dict() gives it: JSON-like (lists, not tuples; names, not enums).
template <class C, class M>
py::object plain_of(const M& x) {
  if constexpr (has_plain<C, M>::value) {
    return C::plain(x);
  } else {
    return C::to(x);
  }
}

template <class M>
py::object Codec<std::optional<M>>::plain(const std::optional<M>& x) {
  return x ? plain_of<Codec<M>>(*x) : py::none();
}

/// Lists of values (numbers, strings, vectors, index tuples): a sequence in, a list out.
template <class M>
struct Codec<std::vector<M>> {
  static constexpr auto name =
      py::detail::io_name("collections.abc.Sequence[", "list[") + Codec<M>::name + py::detail::const_name("]");
  static std::vector<M> from(const py::handle& v, const Slot& s) {
    if (!py::isinstance<py::sequence>(v) || py::isinstance<py::str>(v)) throw Error(s.label + " must be a list.");
    std::vector<M> out;
    std::size_t i = 0;
    for (auto item : py::reinterpret_borrow<py::sequence>(v))
      out.push_back(Codec<M>::from(item, Slot{s.label + "[" + std::to_string(i++) + "]", s.policy}));
    return out;
  }
  static py::object to(const std::vector<M>& x) {
    py::list l;
    for (const M& e : x) l.append(Codec<M>::to(e));
    return std::move(l);
  }
  static py::object plain(const std::vector<M>& x) {
    py::list l;
    for (const M& e : x) l.append(plain_of<Codec<M>>(e));
    return std::move(l);
  }
};

// --- Records --------------------------------------------------------------------

/// A record's field list, shared by everything that Fields<T> installs.
template <class T>
struct Schema {
  struct Entry {
    std::string name;
    bool writable = true;
    bool required = false;
    std::function<void(T&, const py::handle&, const Slot&)> set;  // null: read-only
    std::function<py::object(const T&)> plain;                     // null: not in to_dict()
  };
  std::vector<Entry> entries;
  std::vector<std::pair<std::string, std::string>> aliases;  // read name -> field
  Policy policy;
  std::string class_name;

  static Schema& get() {
    static Schema s;
    return s;
  }
  const Entry* find(const std::string& name) const {
    for (const Entry& e : entries)
      if (e.name == name) return &e;
    return nullptr;
  }
  std::string known() const {
    std::string s;
    for (const Entry& e : entries)
      if (e.set) s += (s.empty() ? "" : ", ") + e.name;
    return s;
  }

  /// Sets one field by name, with the record's messages.
  void set(T& rec, const std::string& key, const py::handle& value, const std::string& at) const {
    const Entry* e = find(key);
    if (e == nullptr || !e->set) throw Error(policy.unknown(at, key, known()));
    e->set(rec, value, Slot{policy.label(at, key), &policy});
  }

  /// Positional arguments (declaration order) and keywords, or a dict.
  void assign(T& rec, const py::args& args, const py::dict& kwargs, const std::string& at) const {
    std::vector<std::string> given;
    std::size_t i = 0;
    for (const Entry& e : entries) {
      if (i == args.size()) break;
      if (!e.set) continue;
      e.set(rec, args[i++], Slot{policy.label(at, e.name), &policy});
      given.push_back(e.name);
    }
    if (i < args.size())
      throw Error(at + ": takes at most " + std::to_string(i) + " positional arguments, got " +
                  std::to_string(args.size()) + ".");
    for (auto kv : kwargs) {
      if (!py::isinstance<py::str>(kv.first)) throw Error(at + ": keys must be strings, got " + type_name(kv.first) + ".");
      const std::string key = kv.first.cast<std::string>();
      for (const std::string& g : given)
        if (g == key) throw Error(at + ": " + key + " is given twice.");
      set(rec, key, kv.second, at);
      given.push_back(key);
    }
    std::string required;
    bool missing = false;
    for (const Entry& e : entries) {
      if (!e.required) continue;
      bool have = false;
      for (const std::string& g : given) have = have || g == e.name;
      missing = missing || !have;
      required += (required.empty() ? "" : " and ") + e.name;
    }
    if (missing) throw Error(at + ": needs " + required + ".");
  }

  /// The record from an instance of its class, or from a dict of its fields.
  T from_py(const py::handle& obj, const std::string& at) const {
    if (py::isinstance<T>(obj)) return obj.cast<T>();
    if (obj.is_none()) return T{};
    if (!py::isinstance<py::dict>(obj))
      throw Error(at + " must be a " + class_name + " or a dict, got " + type_name(obj) + ".");
    T rec{};
    assign(rec, py::tuple(), py::reinterpret_borrow<py::dict>(obj), at);
    return rec;
  }

  py::dict to_dict(const T& rec) const {
    py::dict d;
    for (const Entry& e : entries)
      if (e.plain) d[py::str(e.name)] = e.plain(rec);
    return d;
  }
};

/// A nested record (a field whose type is itself bound with Fields): an
/// instance or a dict in, the instance out.
template <class T>
struct RecordCodec {
  static constexpr auto name = py::detail::const_name<T>();
  static T from(const py::handle& v, const Slot& s) { return Schema<T>::get().from_py(v, s.label); }
  static py::object to(const T& x) { return py::cast(x); }
  static py::object plain(const T& x) { return Schema<T>::get().to_dict(x); }
};

/// A list of records: instances or dicts in, a list of instances out (a copy:
/// assign the list again after changing it).
template <class T>
struct RecordListCodec {
  static constexpr auto name = py::detail::const_name("list[") + py::detail::const_name<T>() + py::detail::const_name("]");
  static std::vector<T> from(const py::handle& v, const Slot& s) {
    if (!py::isinstance<py::sequence>(v) || py::isinstance<py::str>(v))
      throw Error(s.label + " must be a list of " + Schema<T>::get().class_name + " (or dicts).");
    std::vector<T> out;
    std::size_t i = 0;
    for (auto item : py::reinterpret_borrow<py::sequence>(v))
      out.push_back(Schema<T>::get().from_py(item, s.label + "[" + std::to_string(i++) + "]"));
    return out;
  }
  static py::object to(const std::vector<T>& x) {
    py::list l;
    for (const T& r : x) l.append(py::cast(r));
    return std::move(l);
  }
  static py::object plain(const std::vector<T>& x) {
    py::list l;
    for (const T& r : x) l.append(Schema<T>::get().to_dict(r));
    return std::move(l);
  }
};

/// The name of an argument that takes a record or a dict of its fields.
template <class T>
struct RecordOrDict {
  static constexpr auto name = py::detail::const_name<T>() + py::detail::const_name(" | dict[str, typing.Any]");
};

/// A Python object passed through, named in the stub as its codec says.
template <class C>
struct Typed {
  py::object obj;
};

}  // namespace oitrack::py_bind

namespace pybind11::detail {
template <class C>
struct type_caster<oitrack::py_bind::Typed<C>> {
  PYBIND11_TYPE_CASTER(oitrack::py_bind::Typed<C>, C::name);
  bool load(handle src, bool) {
    value.obj = reinterpret_borrow<object>(src);
    return true;
  }
  static handle cast(const oitrack::py_bind::Typed<C>& v, return_value_policy, handle) { return v.obj.inc_ref(); }
};
}  // namespace pybind11::detail

namespace oitrack::py_bind {

struct Required {};

template <class T>
class Fields {
 public:
  Fields(py::handle scope, const char* name, const char* doc, Policy policy) : cls_(scope, name, doc) {
    Schema<T>& s = Schema<T>::get();
    s.entries.clear();
    s.aliases.clear();
    s.policy = std::move(policy);
    s.class_name = name;
  }

  /// A read-write field (codec C, by default the field type's).
  template <class C = void, class M, class... Opt>
  Fields& field(const char* name, M T::*pm, const char* doc, Opt...) {
    return field_at<C, M>(name, [pm](T& r) -> M& { return r.*pm; }, doc, (std::is_same_v<Opt, Required> || ...));
  }

  /// A read-write field reached through an accessor (e.g. a member of a member).
  template <class C = void, class M, class Acc>
  Fields& field_at(const char* name, Acc acc, const char* doc, bool required = false) {
    using Cd = std::conditional_t<std::is_void_v<C>, Codec<M>, C>;
    typename Schema<T>::Entry e;
    e.name = name;
    e.required = required;
    e.set = [acc](T& r, const py::handle& v, const Slot& s) { acc(r) = Cd::from(v, s); };
    e.plain = [acc](const T& r) { return plain_of<Cd>(acc(const_cast<T&>(r))); };
    Schema<T>::get().entries.push_back(e);
    const std::string label = Schema<T>::get().class_name + "." + name;
    cls_.def_property(
        name, [acc](T& r) { return Typed<Cd>{Cd::to(acc(r))}; },
        [acc, label](T& r, const Typed<Cd>& v) {
          const Schema<T>& s = Schema<T>::get();
          acc(r) = Cd::from(v.obj, Slot{label, &s.policy});
        },
        doc);
    return *this;
  }

  /// A nested record, changed in place through the attribute (cfg.rail.half_length = ...).
  template <class M>
  Fields& record(const char* name, M T::*pm, const char* doc) {
    using Cd = RecordCodec<M>;
    typename Schema<T>::Entry e;
    e.name = name;
    e.set = [pm](T& r, const py::handle& v, const Slot& s) { r.*pm = Cd::from(v, s); };
    e.plain = [pm](const T& r) { return Cd::plain(r.*pm); };
    Schema<T>::get().entries.push_back(e);
    const std::string label = Schema<T>::get().class_name + "." + name;
    cls_.def_property(
        name, [pm](T& r) -> M& { return r.*pm; },
        [pm, label](T& r, const Typed<Cd>& v) { r.*pm = Cd::from(v.obj, Slot{label, &Schema<T>::get().policy}); },
        py::return_value_policy::reference_internal, doc);
    return *this;
  }

  /// A read-only field (statistics).
  template <class C = void, class M>
  Fields& readonly(const char* name, M T::*pm, const char* doc) {
    return computed<C>(name, [pm](const T& r) -> const M& { return r.*pm; }, doc);
  }

  /// A read-only value computed from the record (in to_dict() too).
  template <class C = void, class F>
  Fields& computed(const char* name, F get, const char* doc) {
    using M = std::decay_t<std::invoke_result_t<F, const T&>>;
    using Cd = std::conditional_t<std::is_void_v<C>, Codec<M>, C>;
    typename Schema<T>::Entry e;
    e.name = name;
    e.writable = false;
    e.plain = [get](const T& r) { return plain_of<Cd>(get(r)); };
    Schema<T>::get().entries.push_back(e);
    cls_.def_property_readonly(name, [get](const T& r) { return Typed<Cd>{Cd::to(get(r))}; }, doc);
    return *this;
  }

  /// A second name for reading a field (a key the former dicts used); not in
  /// `fields` nor to_dict().
  template <class C = void, class M>
  Fields& alias(const char* name, M T::*pm, const char* field) {
    using Cd = std::conditional_t<std::is_void_v<C>, Codec<M>, C>;
    Schema<T>::get().aliases.emplace_back(name, field);
    cls_.def_property_readonly(name, [pm](const T& r) { return Typed<Cd>{Cd::to(r.*pm)}; },
                               (std::string("Same as ") + field + ".").c_str());
    return *this;
  }

  py::class_<T>& cls() { return cls_; }

  /// Installs what the field list gives: construction, to_dict, by-name reading, ...
  py::class_<T>& finish() {
    const std::string cname = Schema<T>::get().class_name;
    cls_.def(py::init([cname](const py::args& args, const py::kwargs& kwargs) {
               T rec{};
               Schema<T>::get().assign(rec, args, kwargs, Schema<T>::get().policy.quoted ? Schema<T>::get().policy.where
                                                                                           : cname);
               return rec;
             }),
             ("A " + cname + " with the defaults, the given fields (positional in the order of `fields`, or by name) "
              "replaced; an unknown name or a bad value raises ValueError.")
                 .c_str());
    cls_.def_static(
        "from_dict", [](const py::dict& d) { return Schema<T>::get().from_py(d, Schema<T>::get().policy.where); },
        py::arg("d"), "The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.");
    cls_.def("to_dict", [](const T& r) { return Schema<T>::get().to_dict(r); },
             "The fields as a dict of plain Python values (lists, numbers, strings).");
    cls_.def("copy", [](const T& r) { return T(r); }, "A copy.");
    cls_.def(
        "replace",
        [cname](const T& r, const py::kwargs& kwargs) {
          T out(r);
          const Schema<T>& s = Schema<T>::get();
          s.assign(out, py::tuple(), kwargs, s.policy.quoted ? s.policy.where : cname);
          return out;
        },
        "A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.");
    cls_.def("__copy__", [](const T& r) { return T(r); });
    cls_.def("__deepcopy__", [](const T& r, const py::dict&) { return T(r); }, py::arg("memo"));
    cls_.def("keys", [](const T&) {
      py::list l;
      for (const auto& e : Schema<T>::get().entries) l.append(py::str(e.name));
      return l.cast<std::vector<std::string>>();
    }, "The field names (read access by name: rec[name]).");
    cls_.def("__getitem__", [](py::object self, const std::string& key) -> py::object {
      const Schema<T>& s = Schema<T>::get();
      bool ok = s.find(key) != nullptr;
      for (const auto& a : s.aliases) ok = ok || a.first == key;
      if (!ok) throw py::key_error(key);
      return self.attr(py::str(key));
    });
    cls_.def("__contains__", [](const T&, const py::object& key) {
      if (!py::isinstance<py::str>(key)) return false;
      const std::string k = key.cast<std::string>();
      const Schema<T>& s = Schema<T>::get();
      bool ok = s.find(k) != nullptr;
      for (const auto& a : s.aliases) ok = ok || a.first == k;
      return ok;
    });
    cls_.def("__eq__", [](const T& a, const py::object& b) {
      if (!py::isinstance<T>(b)) return false;
      return Schema<T>::get().to_dict(a).equal(Schema<T>::get().to_dict(b.cast<const T&>()));
    });
    cls_.attr("__hash__") = py::none();
    cls_.def("__repr__", [cname](const T& r) {
      std::string s = cname + "(";
      bool first = true;
      for (auto kv : Schema<T>::get().to_dict(r)) {
        s += (first ? "" : ", ") + std::string(py::str(kv.first)) + "=" + std::string(py::repr(kv.second));
        first = false;
      }
      return s + ")";
    });
    py::list names;
    for (const auto& e : Schema<T>::get().entries) names.append(py::str(e.name));
    cls_.attr("fields") = py::tuple(names);
    return cls_;
  }

 private:
  py::class_<T> cls_;
};

}  // namespace oitrack::py_bind
