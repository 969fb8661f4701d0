// `crowddrone aggregate` through the real binary: stdin in, stdout and stderr out.
#include <catch2/catch.hpp>
#include <string>

#include "tests/support/run_binary.hpp"

TEST_CASE("aggregate: Mob turns every vote into a decision line", "[cli]") {
  BinaryResult r = run_binary("aggregate --aggregator mob",
                              "{\"t\": 0.5, \"worker\": \"w1\", \"action\": \"forward\"}\n"
                              "{\"t\": 1.25, \"worker\": \"w2\", \"action\": \"left\"}\n"
                              "{\"t\": 1.25, \"worker\": \"w1\", \"action\": \"backward\"}\n");
  CHECK(r.status == 0);
  CHECK(r.out ==
        "{\"angular\":0,\"linear\":1,\"t\":0.5}\n"
        "{\"angular\":1,\"linear\":0,\"t\":1.25}\n"
        "{\"angular\":0,\"linear\":-1,\"t\":1.25}\n");
  CHECK(r.err.empty());
}

TEST_CASE("aggregate: Leader decides at the election and writes nothing for ignored votes",
          "[cli]") {
  BinaryResult r = run_binary("aggregate --aggregator leader --window 1",
                              "{\"t\": 0.2, \"worker\": \"a\", \"action\": \"left\"}\n"
                              "{\"t\": 0.4, \"worker\": \"b\", \"action\": \"left\"}\n"
                              "{\"t\": 1.5, \"worker\": \"b\", \"action\": \"right\"}\n"
                              "{\"t\": 1.6, \"worker\": \"a\", \"action\": \"forward\"}\n");
  CHECK(r.status == 0);
  // Election at T = 1 (window 1): a and b tie, a voted first; a's left is decided at 1.
  CHECK(r.out ==
        "{\"angular\":1,\"linear\":0,\"t\":1.0}\n"
        "{\"angular\":0,\"linear\":1,\"t\":1.6}\n");
}

TEST_CASE("aggregate: bad lines are reported with their number and skipped", "[cli]") {
  BinaryResult r = run_binary("aggregate --aggregator borda",
                              "{\"t\": 0.5, \"worker\": \"w1\", \"action\": \"forward\"}\n"
                              "not json\n"
                              "{\"t\": 0.6, \"worker\": \"w1\", \"action\": \"up\"}\n"
                              "{\"t\": 0.7, \"action\": \"left\"}\n"
                              "{\"t\": 0.1, \"worker\": \"w2\", \"action\": \"left\"}\n"
                              "{\"t\": \"soon\", \"worker\": \"w2\", \"action\": \"left\"}\n"
                              "[1, 2]\n"
                              "\n"
                              "{\"t\": 0.9, \"worker\": \"w2\", \"action\": \"left\"}\n");
  CHECK(r.status == 1);
  CHECK(r.out ==
        "{\"angular\":0,\"linear\":1,\"t\":0.5}\n"
        "{\"angular\":1,\"linear\":1,\"t\":0.9}\n");
  CHECK_THAT(r.err, Catch::Contains("line 2: invalid JSON"));
  CHECK_THAT(r.err, Catch::Contains("line 3: unknown action 'up'"));
  CHECK_THAT(r.err, Catch::Contains("line 4: missing field 'worker'"));
  CHECK_THAT(r.err, Catch::Contains("line 5: time goes backwards (0.1 after 0.5)"));
  CHECK_THAT(r.err, Catch::Contains("line 6: field 't' must be a number"));
  CHECK_THAT(r.err, Catch::Contains("line 7: expected a JSON object"));
  CHECK_THAT(r.err, !Catch::Contains("line 8"));
  CHECK_THAT(r.err, !Catch::Contains("line 9"));
}

TEST_CASE("aggregate: a leave stops a member's votes from counting", "[cli]") {
  BinaryResult r = run_binary("aggregate --aggregator majority",
                              "{\"t\": 0.1, \"worker\": \"a\", \"action\": \"forward\"}\n"
                              "{\"t\": 0.2, \"worker\": \"a\", \"type\": \"leave\"}\n"
                              "{\"t\": 0.3, \"worker\": \"b\", \"action\": \"left\"}\n"
                              "{\"t\": 0.4, \"worker\": \"c\", \"type\": \"wave\"}\n");
  CHECK(r.status == 1);
  CHECK(r.out ==
        "{\"angular\":0,\"linear\":1,\"t\":0.1}\n"
        "{\"angular\":1,\"linear\":0,\"t\":0.3}\n");
  CHECK_THAT(r.err, Catch::Contains("line 4: unknown type 'wave'"));
}

TEST_CASE("aggregate: usage errors exit 2 and say what is valid", "[cli]") {
  BinaryResult unknown = run_binary("aggregate --aggregator copeland", "");
  CHECK(unknown.status == 2);
  CHECK_THAT(unknown.err, Catch::Contains("mob, leader, majority, borda, weighted-borda, kemeny"));
  BinaryResult missing = run_binary("aggregate", "");
  CHECK(missing.status == 2);
  CHECK_THAT(missing.err, Catch::Contains("--aggregator' is required"));
  BinaryResult bad_number = run_binary("aggregate --aggregator mob --window two", "");
  CHECK(bad_number.status == 2);
  CHECK_THAT(bad_number.err, Catch::Contains("'--window' expects a number"));
  BinaryResult bad_alpha = run_binary("aggregate --aggregator mob --alpha 3", "");
  CHECK(bad_alpha.status == 2);
  CHECK_THAT(bad_alpha.err, Catch::Contains("alpha: expected a number in [0, 1]"));
  BinaryResult stray = run_binary("aggregate --aggregator mob extra", "");
  CHECK(stray.status == 2);
}

TEST_CASE("crowddrone --help, --version and unknown subcommands", "[cli]") {
  BinaryResult help = run_binary("--help", "");
  CHECK(help.status == 0);
  CHECK_THAT(help.out, Catch::Contains("aggregate"));
  BinaryResult sub_help = run_binary("aggregate --help", "");
  CHECK(sub_help.status == 0);
  CHECK_THAT(sub_help.out, Catch::Contains("--window"));
  BinaryResult version = run_binary("--version", "");
  CHECK(version.status == 0);
  CHECK_THAT(version.out, Catch::StartsWith("crowddrone "));
  BinaryResult nope = run_binary("fly", "");
  CHECK(nope.status == 2);
  CHECK_THAT(nope.err, Catch::Contains("unknown subcommand 'fly'"));
}
