// The crowddrone executable: everything it does lives in crowddrone::server.
#include "server/cli/cli.hpp"

int main(int argc, char** argv) { return crowddrone::server::run_cli(argc, argv); }
