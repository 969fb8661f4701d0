// One asynchronous Asio/Beast operation run to its end on the caller's
// io_context, for the tests' clients. Header-only.
#pragma once

#include <cstddef>
#include <utility>

#include <boost/asio/io_context.hpp>
#include <boost/beast/core/error.hpp>

namespace crowddrone::test {

// Beast's timeouts (tcp_stream::expires_after) bound asynchronous operations
// only: a synchronous read on a quiet socket waits for ever, and one such test
// holds ctest's "servers" lock until CI's limit. So the clients' reads and
// handshakes run asynchronously here, on the client's own io_context, until
// they complete or the stream's timer closes the socket (a timed-out WebSocket
// is closed: Beast fails a stream on any error).
template <class Initiate>
boost::beast::error_code bounded(boost::asio::io_context& ioc, Initiate&& initiate) {
  boost::beast::error_code result;
  bool done = false;
  std::forward<Initiate>(initiate)([&](boost::beast::error_code ec, auto&&...) {
    result = ec;
    done = true;
  });
  ioc.restart();
  while (!done && ioc.run_one() != 0) {
  }
  return result;
}

// One read_some of `stream` into `buffer`, bounded as above: why it ended
// (none) and the bytes read.
template <class Stream, class Buffer>
std::pair<boost::beast::error_code, std::size_t> bounded_read_some(boost::asio::io_context& ioc,
                                                                   Stream& stream,
                                                                   const Buffer& buffer) {
  std::size_t n = 0;
  const boost::beast::error_code ec = bounded(ioc, [&](auto done) {
    stream.async_read_some(
        buffer, [&n, done = std::move(done)](boost::beast::error_code e, std::size_t got) mutable {
          n = got;
          done(e);
        });
  });
  return {ec, n};
}

}  // namespace crowddrone::test
