// Calls that may block (a read of the SQLite file, a report computed from
// it) run on a thread of their own, never on an io thread: the coroutine that
// needs one awaits it there and resumes on its own executor (its strand).
#pragma once

#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <type_traits>

namespace crowddrone::server {

/// Runs `f` on `blocking` and resumes the caller with what it returned, or
/// with what it threw. Null `blocking`: `f` runs where the caller is.
template <class F>
boost::asio::awaitable<std::invoke_result_t<F&>> off_io(boost::asio::io_context* blocking, F f) {
  namespace net = boost::asio;
  using Result = std::invoke_result_t<F&>;
  if (blocking == nullptr) co_return f();
  co_return co_await net::co_spawn(
      *blocking, [&f]() -> net::awaitable<Result> { co_return f(); }, net::use_awaitable);
}

}  // namespace crowddrone::server
