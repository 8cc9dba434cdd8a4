#pragma once
// A whole file, read-only, as bytes in memory: memory-mapped where the platform has POSIX mmap, so its
// pages are the kernel's page cache (reclaimable, shared with other processes, counted as RssFile, never
// as anonymous memory), otherwise (Windows builds, other platforms) read into an owned buffer.
//
//   auto f = io::MappedFile::open("prepared/sequences.bin", "dataset prepared");   // label names it in errors
//   f->data(), f->size()      the bytes [0, size)
//   f->read(off, n, dst)      copies bytes [off, off + n) into dst with a plain read (pread), not through the
//                             mapping; false when the file is shorter now
//   f->mapped()               true when the bytes are a mapping of the file (false: an owned copy)
//
// Why read(): checking a large file once (CRC-32 of every sequence) through the mapping would leave all of
// it mapped into this process's resident set (and the kernel's fault-around maps 64 KB around every page
// touched, so dropping pages afterwards with madvise does not keep up); reads leave the mapping untouched
// until training uses it, and put the file in the page cache on the way.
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
        if (fd_ >= 0) ::close(fd_);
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
            if (p == MAP_FAILED) {
                ::close(fd);
                fail(what, ": cannot memory-map '", path, "' (", std::strerror(err), ")");
            }
            f->map_ = p;
            f->bytes_ = static_cast<const unsigned char*>(p);
        }
        f->fd_ = fd;  // kept for read()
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

    // Copies bytes [offset, offset + n) into dst by reading the file (not through the mapping). False when
    // they cannot be read (the file was truncated since open).
    bool read(uint64_t offset, uint64_t n, void* dst) const {
        if (offset > size_ || n > size_ - offset) return false;
#if SPARSEPOSE_HAVE_MMAP
        auto* out = static_cast<unsigned char*>(dst);
        while (n > 0) {
            const ssize_t got = ::pread(fd_, out, static_cast<size_t>(std::min<uint64_t>(n, uint64_t(1) << 30)),
                                        static_cast<off_t>(offset));
            if (got < 0 && errno == EINTR) continue;
            if (got <= 0) return false;
            out += got;
            offset += static_cast<uint64_t>(got);
            n -= static_cast<uint64_t>(got);
        }
        return true;
#else
        if (n > 0) std::memcpy(dst, bytes_ + offset, static_cast<size_t>(n));
        return true;
#endif
    }

private:
    MappedFile() = default;
    void* map_ = nullptr;
    int fd_ = -1;
    const unsigned char* bytes_ = nullptr;
    uint64_t size_ = 0;
    std::vector<unsigned char> copy_;  // the fallback's bytes
};

}  // namespace sparsepose::io
