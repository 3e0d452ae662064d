#pragma once
// The tracker's two histories, both preallocated at construction (no heap
// per sample):
//   HistoryRing  the newest entries in arrival order, oldest at index 0 (one
//                per IMU sample: t, u, x, P; a rewind re-runs them);
//   EventRing    entries kept sorted by time in fixed slots, with a free
//                list (the camera frames, which may arrive late and out of
//                order): order_ is a permutation of the slots, the used ones
//                first in time order, then the free ones, so inserting finds
//                a free slot in O(1) and shifts only indices.
#include <cstddef>
#include <vector>

namespace oitrack {

template <class T>
class HistoryRing {
 public:
  /// Sets the capacity and empties the ring (start-up only: it allocates).
  void reserve(std::size_t capacity) {
    buf_.assign(capacity, T{});
    clear();
  }
  std::size_t capacity() const { return buf_.size(); }
  int size() const { return n_; }
  bool empty() const { return n_ == 0; }
  void clear() { head_ = n_ = 0; }

  /// Entry i, 0 the oldest. The wrap is a compare, not a division: this runs
  /// a dozen times per IMU sample.
  T& operator[](int i) { return buf_[index(i)]; }
  const T& operator[](int i) const { return buf_[index(i)]; }
  T& newest() { return (*this)[n_ - 1]; }
  const T& newest() const { return (*this)[n_ - 1]; }

  /// The slot of a new newest entry, to be filled by the caller; the oldest
  /// entry falls out when the ring is full.
  T& push() {
    if (n_ == static_cast<int>(buf_.size())) {
      head_ = head_ + 1 == n_ ? 0 : head_ + 1;  // full: n_ is the capacity
      --n_;
    }
    return (*this)[n_++];
  }
  /// Empties the ring and makes its first n slots the entries
  /// (0 ≤ n ≤ capacity), for the caller to fill.
  void reset_to(int n) {
    head_ = 0;
    n_ = n;
  }

  /// The first index whose time(entry) ≥ t, scanning back from the newest
  /// (late frames are recent); size() if none.
  template <class TimeOf>
  int first_at_or_after(double t, TimeOf&& time) const {
    int j = n_;
    while (j > 0 && time((*this)[j - 1]) >= t) --j;
    return j;
  }

 private:
  std::size_t index(int i) const {
    const int n = static_cast<int>(buf_.size());
    const int k = head_ + i;
    return static_cast<std::size_t>(k >= n ? k - n : k);
  }
  std::vector<T> buf_;
  int head_ = 0, n_ = 0;
};

template <class T>
class EventRing {
 public:
  /// Sets the capacity and empties the ring (start-up only: it allocates).
  void reserve(std::size_t capacity) {
    slots_.assign(capacity, T{});
    t_.assign(capacity, 0.0);
    order_.resize(capacity);
    clear();
  }
  std::size_t capacity() const { return slots_.size(); }
  int size() const { return n_; }
  bool full() const { return n_ == static_cast<int>(slots_.size()); }
  void clear() {
    for (std::size_t k = 0; k < order_.size(); ++k) order_[k] = static_cast<int>(k);
    n_ = 0;
  }

  /// The pos-th entry in time order (0 the oldest) and its time.
  T& operator[](int pos) { return slots_[slot_of(pos)]; }
  const T& operator[](int pos) const { return slots_[slot_of(pos)]; }
  double time(int pos) const { return t_[slot_of(pos)]; }

  /// A free slot placed at time t (after the entries with the same time),
  /// returned for the caller to fill. Full: the oldest entry is dropped first
  /// and *dropped set.
  T& insert(double t, bool* dropped = nullptr) {
    if (dropped) *dropped = full();
    if (full()) remove_at(0);
    const int slot = order_[static_cast<std::size_t>(n_)];  // the first free slot
    t_[static_cast<std::size_t>(slot)] = t;
    int pos = n_;
    while (pos > 0 && t_[slot_of(pos - 1)] > t) --pos;
    for (int k = n_; k > pos; --k) order_[static_cast<std::size_t>(k)] = order_[static_cast<std::size_t>(k - 1)];
    order_[static_cast<std::size_t>(pos)] = slot;
    ++n_;
    return slots_[static_cast<std::size_t>(slot)];
  }

  void remove_at(int pos) {
    const int slot = order_[static_cast<std::size_t>(pos)];
    for (int k = pos; k + 1 < n_; ++k) order_[static_cast<std::size_t>(k)] = order_[static_cast<std::size_t>(k + 1)];
    --n_;
    order_[static_cast<std::size_t>(n_)] = slot;  // first of the free ones
  }

 private:
  std::size_t slot_of(int pos) const { return static_cast<std::size_t>(order_[static_cast<std::size_t>(pos)]); }
  std::vector<T> slots_;
  std::vector<double> t_;
  std::vector<int> order_;
  int n_ = 0;
};

}  // namespace oitrack
