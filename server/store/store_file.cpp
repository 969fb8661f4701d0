// The store's file guard (store.hpp): what happens when the file at the
// path is no longer the one the store opened.
#include <filesystem>
#include <mutex>
#include <string>
#include <system_error>
#include <utility>

#include "server/store/store.hpp"
#include "server/store/store_db.hpp"

namespace crowddrone::server {

using namespace store_detail;

// What happens when the file at path_ is no longer the one we opened.
//
// Decision: when the path is gone (deleted, or moved away), the store
// recreates the file there: the schema and this store's run rows (same ids),
// then it goes on committing (and the secrets it handed out, in meta). The rest of a live run is
// worth keeping, and the loss is exact and visible: every row this store had committed to the old
// file is counted in rows_lost (and rows_dropped), last_error says what happened and
// files_recreated counts it. When the path names another file (replaced), the store never writes
// into it: it stays degraded, keeping its rows pending (dropped, counted, past max_pending_rows or
// at close()), until the path is gone again. It does not recreate either when a -wal or -shm that
// is not ours sits at the path (another process still using the old file): SQLite would read that
// WAL into the new file.
//
// Returns true when db_ is open on the file at path_; else false with `error`.
// The caller holds db_mutex_.
bool Store::ensure_file(std::string& error) {
  if (db_) {
    if (file_is_ours()) return true;
    give_up_file();
  }
  if (!absent(path_)) {
    error = path_.string() + ": " + orphan_note_ + "; not writing into the file now at this path";
    return false;
  }
  for (const char* suffix : {"-wal", "-shm"})
    if (!absent(sibling(path_, suffix))) {
      error = path_.string() + ": " + orphan_note_ +
              "; cannot recreate it: " + sibling(path_, suffix).string() +
              " belongs to the old file";
      return false;
    }
  try {
    auto db = open_db(path_, max_page_count_);
    for (const rows::RunStart& run : runs_) {
      run.bind(db->run_start);
      db->run_start.step();
      db->run_start.reset();
    }
    for (const auto& [key, value] : secrets_)  // tokens signed with them stay valid
      put_meta(db->conn, key, value, /*replace=*/true);
    db_ = std::move(db);
  } catch (const StoreError& e) {
    std::error_code ignored;  // a half-made file would only be mistaken for the log
    fs::remove(path_, ignored);
    fs::remove(sibling(path_, "-wal"), ignored);
    fs::remove(sibling(path_, "-shm"), ignored);
    error = path_.string() + ": " + orphan_note_ + "; cannot recreate it: " + e.what();
    return false;
  }
  std::lock_guard lock(mutex_);
  ++stats_.files_recreated;
  stats_.last_error = path_.string() + ": " + orphan_note_ + "; recreated it with " +
                      std::to_string(runs_.size()) + " run rows";
  return true;
}

// True when db_'s file is still the one at path_ (or nothing shows it is
// not); else false, with orphan_note_ saying what became of it.
bool Store::file_is_ours() {
  if (absent(path_)) {
    orphan_note_ = "the database file was deleted (or moved away)";
    return false;
  }
  const std::optional<FileId> now = identity(path_);
  if (!now || *now == db_->main) return true;
  orphan_note_ = "the database file was replaced by another file";
  return false;
}

// Counts every row this store wrote as lost (they went with db_'s file) and
// closes db_.
void Store::give_up_file() {
  std::uint64_t lost = 0;
  {
    std::lock_guard lock(mutex_);
    lost = stats_.rows_written;
    stats_.rows_written = 0;
    stats_.rows_dropped += lost;
    stats_.rows_lost += lost;
    orphan_note_ += " (" + std::to_string(lost) + " rows of this store went with it)";
    if (lost > 0) note_drop(Drop::lost, path_.string() + ": " + orphan_note_);
  }
  close_orphan();
}

// Closes a connection whose file is no longer at path_. What the WAL holds
// is checkpointed into that file first (it may live on under another name).
// SQLite does not checkpoint or delete the -wal and -shm of a moved file on
// close, so ours would stay at path_-wal: whatever file gets the name next
// would have our WAL replayed into it. They are removed, but only when they
// are still the files we opened. The caller holds db_mutex_.
void Store::close_orphan() {
  db_->conn.exec_noexcept("PRAGMA wal_checkpoint(TRUNCATE)");
  db_->conn.no_checkpoint_on_close();
  const std::optional<FileId> wal = db_->wal, shm = db_->shm;
  db_.reset();
  for (const auto& [suffix, at_open] : {std::pair{"-wal", wal}, std::pair{"-shm", shm}}) {
    const fs::path p = sibling(path_, suffix);
    std::error_code ignored;
    if (at_open && identity(p) == at_open) fs::remove(p, ignored);
  }
}

}  // namespace crowddrone::server
