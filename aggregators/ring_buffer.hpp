// A FIFO queue on one growable array: push at the back, pop at the front.
// Unlike std::deque it frees nothing and allocates only when it outgrows its
// capacity, so a window whose vote rate is steady allocates nothing per vote.
#pragma once

#include <cstddef>
#include <utility>
#include <vector>

namespace crowddrone::agg {

template <class T>
class RingBuffer {
 public:
  bool empty() const { return size_ == 0; }
  std::size_t size() const { return size_; }

  const T& front() const { return buf_[head_]; }
  /// i-th element from the front; requires i < size().
  const T& operator[](std::size_t i) const { return buf_[(head_ + i) & (buf_.size() - 1)]; }

  void push_back(const T& value) {
    if (size_ == buf_.size()) grow();
    buf_[(head_ + size_) & (buf_.size() - 1)] = value;
    ++size_;
  }

  /// Requires !empty().
  void pop_front() {
    head_ = (head_ + 1) & (buf_.size() - 1);
    --size_;
  }

 private:
  // Capacity stays a power of two so that wrapping is a mask.
  void grow() {
    std::vector<T> bigger(buf_.empty() ? 64 : buf_.size() * 2);
    for (std::size_t i = 0; i < size_; ++i) bigger[i] = (*this)[i];
    buf_ = std::move(bigger);
    head_ = 0;
  }

  std::vector<T> buf_;
  std::size_t head_ = 0;
  std::size_t size_ = 0;
};

}  // namespace crowddrone::agg
