// Session tokens (server/study/token.hpp) under a fixed secret. From the
// input (FuzzedDataProvider): a worker, an assignment, an expiry, a "now",
// an edit of the issued token (where, and which byte), and the rest as a
// token of the input's own.
//
// Checked: the issued token checks true for its worker and assignment until
// it expires, and false for any other worker or assignment; an edited token
// checks false; any token that checks true is exactly the one make_token
// issues for its expiry (one spelling per token); nothing throws.
#include <fuzzer/FuzzedDataProvider.h>

#include <charconv>
#include <cstdint>
#include <string>
#include <string_view>

#include "server/study/token.hpp"
#include "tests/fuzz/check.hpp"

namespace study = crowddrone::server::study;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static constexpr std::string_view secret = "fuzz-secret-0123456789abcdef";
  FuzzedDataProvider in(data, size);
  const std::string worker = in.ConsumeRandomLengthString(80);
  const std::string assignment = in.ConsumeRandomLengthString(80);
  const auto expires = in.ConsumeIntegral<std::int64_t>();
  const auto now = in.ConsumeIntegral<std::int64_t>();
  const auto edit_at = in.ConsumeIntegral<std::size_t>();
  const auto edit_byte = in.ConsumeIntegral<char>();
  const int edit_kind = in.ConsumeIntegralInRange(0, 2);  // replace, insert, erase
  const std::string own = in.ConsumeRemainingBytesAsString();

  const std::string token = study::make_token(secret, worker, assignment, expires);
  FUZZ_CHECK(study::check_token(secret, worker, assignment, token, now) == (now < expires),
             "an issued token does not check as its expiry says");
  if (now < expires) {
    FUZZ_CHECK(!study::check_token(secret, worker + "x", assignment, token, now),
               "a token checks for another worker");
    FUZZ_CHECK(!study::check_token(secret, worker, assignment + "x", token, now),
               "a token checks for another assignment");
    if (worker != assignment)
      FUZZ_CHECK(!study::check_token(secret, assignment, worker, token, now),
                 "a token checks with worker and assignment swapped");
    FUZZ_CHECK(!study::check_token("another-secret-0123456789", worker, assignment, token, now),
               "a token checks under another secret");
  }

  std::string edited = token;
  const std::size_t at = edit_at % (token.size() + 1);
  if (edit_kind == 0 && at < edited.size())
    edited[at] = edit_byte;
  else if (edit_kind == 1)
    edited.insert(at, 1, edit_byte);
  else if (at < edited.size())
    edited.erase(at, 1);
  if (edited != token)
    FUZZ_CHECK(!study::check_token(secret, worker, assignment, edited, now),
               "an edited token checks true");

  if (study::check_token(secret, worker, assignment, own, now)) {
    std::int64_t own_expires = 0;
    const auto dot = own.find('.');
    std::from_chars(own.data(), own.data() + dot, own_expires);
    FUZZ_CHECK(own == study::make_token(secret, worker, assignment, own_expires),
               "a token that checks true is not the one issued");
  }
  return 0;
}
