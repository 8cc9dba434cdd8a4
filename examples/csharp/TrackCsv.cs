// A recorded device stream through the sparsepose C API from C#, with the declarations of SparsePose.cs
// (docs/c_api.md) and nothing else: what a Unity integrator pastes, run under Mono.
//
//   mono TrackCsv.exe MODEL.safetensors DEVICES.csv [FRAME [OFFSETS]] [--expect C_OUTPUT.txt]
//
// Reads the device CSV (the 25 columns of docs/track_input.md in the order `sparsepose devices` writes
// them), pushes every sample and prints one line per push exactly as examples/c_tracker/track_csv.c does:
// push index, tick time, valid, model frames run, root translation, the 22 global joint positions. With
// --expect, it instead compares every number with that C program's output for the same arguments and
// prints the largest difference; exit 1 when a line or a number differs by more than 1e-9 (both call the
// same library on the same doubles, so the two should agree exactly).
using System;
using System.Collections.Generic;
using System.Globalization;
using System.IO;
using System.Text;

public static class TrackCsv {
    const int Columns = 25;
    const int Joints = 22;
    const string Header =
        "t,head_px,head_py,head_pz,head_qx,head_qy,head_qz,head_qw,head_tracked," +
        "left_px,left_py,left_pz,left_qx,left_qy,left_qz,left_qw,left_tracked," +
        "right_px,right_py,right_pz,right_qx,right_qy,right_qz,right_qw,right_tracked";
    const double Tolerance = 1e-9;

    static SpDevicePose DeviceAt(double[] v, int first) {
        var d = new SpDevicePose();
        d.position = new double[] { v[first], v[first + 1], v[first + 2] };
        d.rotationXyzw = new double[] { v[first + 3], v[first + 4], v[first + 5], v[first + 6] };
        d.tracked = v[first + 7] != 0.0 ? 1 : 0;
        d.reserved = 0;
        return d;
    }

    static int Frame(string name) {
        switch (name) {
            case "internal": return 0;
            case "amass": return 1;
            case "openxr": return 2;
            case "unity": return 3;
        }
        throw new ArgumentException("unknown frame '" + name + "' (openxr, unity, amass or internal)");
    }

    static int Offsets(string name) {
        if (name == "none") return 0;
        if (name == "vr") return 1;
        throw new ArgumentException("unknown offsets '" + name + "' (none or vr)");
    }

    // The lines of a C output file as numbers (lines starting with '#' skipped).
    static List<double[]> ReadNumbers(string path) {
        var rows = new List<double[]>();
        foreach (var line in File.ReadAllLines(path)) {
            if (line.Length == 0 || line[0] == '#') continue;
            var fields = line.Split(new[] { ' ' }, StringSplitOptions.RemoveEmptyEntries);
            var row = new double[fields.Length];
            for (int i = 0; i < fields.Length; ++i) row[i] = double.Parse(fields[i], CultureInfo.InvariantCulture);
            rows.Add(row);
        }
        return rows;
    }

    static string R(double x) => x.ToString("R", CultureInfo.InvariantCulture);

    public static int Main(string[] args) {
        var positional = new List<string>();
        string expect = null;
        for (int i = 0; i < args.Length; ++i) {
            if (args[i] == "--expect" && i + 1 < args.Length) expect = args[++i];
            else positional.Add(args[i]);
        }
        if (positional.Count < 2 || positional.Count > 4) {
            Console.Error.WriteLine("usage: mono TrackCsv.exe MODEL.safetensors DEVICES.csv [openxr|unity|amass|internal] " +
                                    "[none|vr] [--expect C_OUTPUT.txt]");
            return 2;
        }
        string csvPath = positional[1];
        foreach (var path in new[] { csvPath, expect }) {
            if (path != null && !File.Exists(path)) {
                Console.Error.WriteLine("TrackCsv: cannot open " + path);
                return 2;
            }
        }
        var o = new SpTrackerOptions();
        SparsePose.sp_tracker_options_default(ref o);
        try {
            o.frame = Frame(positional.Count > 2 ? positional[2] : "openxr");
            o.offsets = Offsets(positional.Count > 3 ? positional[3] : "none");
        } catch (ArgumentException e) {
            Console.Error.WriteLine("TrackCsv: " + e.Message);
            return 2;
        }
        Console.Error.WriteLine("sparsepose " + System.Runtime.InteropServices.Marshal.PtrToStringAnsi(SparsePose.sp_version()));
        IntPtr t = SparsePose.sp_tracker_create(positional[0], ref o);
        if (t == IntPtr.Zero) {
            Console.Error.WriteLine("TrackCsv: " + SparsePose.LastError());
            return 1;
        }
        List<double[]> expected = expect != null ? ReadNumbers(expect) : null;

        // Allocated once and passed on every push, as a game loop would.
        var positions = new double[Joints * 3];
        var root = new double[3];
        var values = new double[Columns];
        int status = 0, pushes = 0, lineNo = 0, valid = 0, frames = 0;
        bool headerSeen = false;
        double largest = 0.0;
        string firstMismatch = null;
        foreach (var raw in File.ReadLines(csvPath)) {
            ++lineNo;
            string line = raw.TrimEnd('\r');
            if (line.Length == 0 || line[0] == '#') continue;
            if (!headerSeen) {
                if (line != Header) {
                    Console.Error.WriteLine("TrackCsv: " + csvPath + ":" + lineNo + ": expected the header\n  " + Header);
                    status = 2;
                    break;
                }
                headerSeen = true;
                continue;
            }
            var fields = line.Split(',');
            bool parsed = fields.Length == Columns;
            for (int c = 0; parsed && c < Columns; ++c)
                parsed = double.TryParse(fields[c], NumberStyles.Float, CultureInfo.InvariantCulture, out values[c]);
            if (!parsed) {
                Console.Error.WriteLine("TrackCsv: " + csvPath + ":" + lineNo + ": not " + Columns + " comma-separated numbers");
                status = 2;
                break;
            }
            var head = DeviceAt(values, 1);
            var left = DeviceAt(values, 9);
            var right = DeviceAt(values, 17);
            SpPoseInfo info;
            if (SparsePose.sp_tracker_push(t, values[0], ref head, ref left, ref right) != 0 ||
                SparsePose.sp_tracker_get_pose(t, null, null, positions, null, root, out info) != 0) {
                Console.Error.WriteLine("TrackCsv: " + csvPath + ":" + lineNo + ": " + SparsePose.LastError());
                status = 1;
                break;
            }
            var row = new List<double> { pushes, info.time, info.valid, info.modelFramesRun };
            row.AddRange(root);
            row.AddRange(positions);
            foreach (var x in positions)
                if (double.IsNaN(x) || double.IsInfinity(x)) status = 1;
            if (expected == null) {
                var sb = new StringBuilder();
                sb.Append(pushes).Append(' ').Append(R(info.time)).Append(' ').Append(info.valid).Append(' ')
                  .Append(info.modelFramesRun);
                for (int k = 4; k < row.Count; ++k) sb.Append(' ').Append(R(row[k]));
                Console.WriteLine(sb.ToString());
            } else if (pushes >= expected.Count || expected[pushes].Length != row.Count) {
                firstMismatch = firstMismatch ?? "push " + pushes + ": the C output has no line of " + row.Count + " numbers";
            } else {
                for (int k = 0; k < row.Count; ++k) {
                    double d = Math.Abs(row[k] - expected[pushes][k]);
                    if (!(d <= Tolerance))
                        firstMismatch = firstMismatch ?? "push " + pushes + ", number " + k + ": C# " + R(row[k]) +
                                                             ", C " + R(expected[pushes][k]);
                    if (d > largest) largest = d;
                }
            }
            ++pushes;
            valid += info.valid;
            frames += info.modelFramesRun;
        }
        SparsePose.sp_tracker_destroy(t);
        if (status == 0 && !headerSeen) {
            Console.Error.WriteLine("TrackCsv: " + csvPath + ": no header line");
            status = 2;
        }
        Console.Error.WriteLine("TrackCsv: " + pushes + " pushes, " + valid + " valid poses, " + frames +
                                " model frames at 30 fps");
        if (expected != null && status == 0) {
            if (firstMismatch == null && expected.Count != pushes)
                firstMismatch = "the C output has " + expected.Count + " lines, C# made " + pushes + " pushes";
            if (firstMismatch != null) {
                Console.Error.WriteLine("TrackCsv: differs from " + expect + ": " + firstMismatch);
                return 1;
            }
            Console.WriteLine("C# and C agree on " + pushes + " pushes (22 joints, root, tick, validity): largest " +
                              "difference " + R(largest) + " m");
        }
        return status;
    }
}
