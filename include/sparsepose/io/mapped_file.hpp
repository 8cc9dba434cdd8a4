#pragma once
// A whole file, read-only, as bytes in memory: memory-mapped where the platform has POSIX mmap, so its
// pages are the kernel's page cache (reclaimable, shared with other processes, counted as RssFile, never
// as anonymous memory), otherwise (Windows builds, other platforms) read into an owned buffer.
//
//   auto f = io::MappedFile::open("prepared/sequences.bin", "dataset prepared");   // label names it in errors
//   f->data(), f->size()      the bytes [0, size)
//   f->release(off, n)        drops the pages holding [off, off + n) from this process's resident set
//                             (madvise MADV_DONTNEED: they are re-read from the page cache when touched);
//                             a no-op for the read-into-memory fallback
//   f->mapped()               true when the bytes are a mapping of the file (false: an owned copy)
//
// Held by shared_ptr: whatever points into the bytes (data::SequenceData's array views, the latent cache)
// keeps a reference, so the mapping lives as long as its last user. The file must not be truncated or
// rewritten in place while mapped (our writers replace files by renaming a new one into place, which leaves
// an existing mapping on the old inode intact).
#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "../core/error.hpp"

#if defined(__unix__) || defined(__APPLE__)
#define SPARSEPOSE_HAVE_MMAP 1
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#else
#define SPARSEPOSE_HAVE_MMAP 0
#endif

namespace sparsepose::io {

class MappedFile {
public:
    MappedFile(const MappedFile&) = delete;
    MappedFile& operator=(const MappedFile&) = delete;
    ~MappedFile() {
#if SPARSEPOSE_HAVE_MMAP
        if (map_ != nullptr) ::munmap(map_, static_cast<size_t>(size_));
#endif
    }

    // `what` prefixes error messages (e.g. "dataset DIR").
    static std::shared_ptr<const MappedFile> open(const std::string& path, const std::string& what) {
        std::shared_ptr<MappedFile> f(new MappedFile());
#if SPARSEPOSE_HAVE_MMAP
        const int fd = ::open(path.c_str(), O_RDONLY);
        if (fd < 0) fail(what, ": cannot open '", path, "' (", std::strerror(errno), ")");
        struct stat st {};
        if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
            ::close(fd);
            fail(what, ": '", path, "' is not a regular file");
        }
        f->size_ = static_cast<uint64_t>(st.st_size);
        if (f->size_ > 0) {
            void* p = ::mmap(nullptr, static_cast<size_t>(f->size_), PROT_READ, MAP_SHARED, fd, 0);
            const int err = errno;
            ::close(fd);  // the mapping keeps its own reference to the file
            if (p == MAP_FAILED) fail(what, ": cannot memory-map '", path, "' (", std::strerror(err), ")");
            f->map_ = p;
            f->bytes_ = static_cast<const unsigned char*>(p);
        } else {
            ::close(fd);
        }
#else
        std::ifstream in(path, std::ios::binary | std::ios::ate);
        if (!in) fail(what, ": cannot open '", path, "'");
        const std::streamoff size = in.tellg();
        if (size < 0) fail(what, ": cannot determine the size of '", path, "'");
        f->copy_.resize(static_cast<size_t>(size));
        in.seekg(0);
        if (size > 0 && !in.read(reinterpret_cast<char*>(f->copy_.data()), static_cast<std::streamsize>(size)))
            fail(what, ": cannot read '", path, "'");
        f->size_ = static_cast<uint64_t>(size);
        f->bytes_ = f->copy_.data();
#endif
        return f;
    }

    const unsigned char* data() const { return bytes_; }
    uint64_t size() const { return size_; }
    bool mapped() const { return map_ != nullptr; }
    // True when p lies inside the bytes.
    bool contains(const void* p) const {
        const auto* b = static_cast<const unsigned char*>(p);
        return bytes_ != nullptr && b >= bytes_ && b < bytes_ + size_;
    }

    // Drops the resident pages holding [offset, offset + n) (rounded out to whole pages) from this process.
    // Why: reading a large file through the mapping once (to check it) would otherwise leave all of it
    // counted in this process's resident set until the kernel needs the memory. Safe for any range: the
    // mapping is read-only and shared, so a dropped page (also one shared with a neighbouring sequence that
    // is in use) is only re-read from the page cache when it is touched again; no data is lost.
    void release(uint64_t offset, uint64_t n) const {
#if SPARSEPOSE_HAVE_MMAP
        if (map_ == nullptr || offset >= size_ || n == 0) return;
        n = std::min(n, size_ - offset);
        const auto page = static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
        const uint64_t first = offset / page * page, last = (offset + n + page - 1) / page * page;
        ::madvise(static_cast<unsigned char*>(map_) + first, static_cast<size_t>(last - first), MADV_DONTNEED);
#else
        (void)offset;
        (void)n;
#endif
    }

private:
    MappedFile() = default;
    void* map_ = nullptr;
    const unsigned char* bytes_ = nullptr;
    uint64_t size_ = 0;
    std::vector<unsigned char> copy_;  // the fallback's bytes
};

}  // namespace sparsepose::io
