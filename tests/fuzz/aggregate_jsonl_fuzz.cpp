// The `aggregate` command's JSON Lines reader (server/cli/vote_lines.hpp):
// read_vote_lines over the input, into a real aggregator. The first byte
// picks the aggregator ('0' mob, '1' leader, '2' majority, '3' borda, '4'
// weighted-borda, '5' kemeny; any byte, modulo 6) and the rest is the stream.
//
// Checked: nothing throws and every input is read in well under the
// harness's timeout (libFuzzer's -timeout); every line is counted, and bad
// ones are reported (only when there are some); the decisions come in time
// order, at finite times no later than max_vote_time_s, and each component
// is -1, 0 or +1.
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>
#include <string_view>

#include "aggregators/aggregator.hpp"
#include "server/cli/vote_lines.hpp"
#include "tests/fuzz/check.hpp"

namespace agg = crowddrone::agg;
using crowddrone::server::read_vote_lines;
using crowddrone::server::VoteLinesRead;

namespace {

class CheckingSink final : public agg::DecisionSink {
 public:
  explicit CheckingSink(double max_t_s) : max_t_s_(max_t_s) {}
  void decide(double t_s, agg::Decision d) override {
    FUZZ_CHECK(std::isfinite(t_s) && t_s >= last_t_s, "a decision out of time order");
    FUZZ_CHECK(t_s <= max_t_s_, "a decision later than any line may be");
    FUZZ_CHECK(d.linear >= -1 && d.linear <= 1 && d.angular >= -1 && d.angular <= 1,
               "a decision component outside -1, 0, +1");
    last_t_s = t_s;
  }
  double last_t_s = 0;

 private:
  double max_t_s_;
};

std::size_t count(std::string_view text, std::string_view what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string_view::npos;
       at = text.find(what, at + what.size()))
    ++n;
  return n;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const auto names = agg::aggregator_names();
  const agg::Params params;
  const auto aggregator =
      agg::make_aggregator(names[static_cast<std::uint8_t>(data[0] - '0') % names.size()], params);
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  std::istringstream in(text);
  std::ostringstream errors;
  const double max_t_s = crowddrone::server::max_vote_time_s(params);
  CheckingSink sink(max_t_s);
  const VoteLinesRead read = read_vote_lines(in, *aggregator, max_t_s, sink, errors);

  const std::size_t lines = count(text, "\n") + (text.empty() || text.back() == '\n' ? 0 : 1);
  FUZZ_CHECK(read.lines == lines, "a line not counted, or counted twice");
  FUZZ_CHECK(read.bad <= read.lines, "more bad lines than lines");
  FUZZ_CHECK((read.bad == 0) == errors.str().empty(), "bad lines not reported, or good ones");
  return 0;
}
