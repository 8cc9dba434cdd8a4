// The P/Invoke declarations of the sparsepose C API exactly as docs/c_api.md gives them ("Calling it from C#"),
// for Unity (Assets/Plugins) or any .NET / Mono program. tests/test_repo_csharp.cpp checks that this file
// after these comment lines is that block of the document, character for character.
using System;
using System.Runtime.InteropServices;

[StructLayout(LayoutKind.Sequential)]
public struct SpDevicePose {
    [MarshalAs(UnmanagedType.ByValArray, SizeConst = 3)] public double[] position;
    [MarshalAs(UnmanagedType.ByValArray, SizeConst = 4)] public double[] rotationXyzw;
    public int tracked;
    public int reserved;
}

[StructLayout(LayoutKind.Sequential)]
public struct SpTrackerOptions {
    public int structSize, frame, offsets, precision;
    public double floorHeight, userHeight, maxJumpM, holdSeconds, quaternionTolerance, maxGapSeconds;
}

[StructLayout(LayoutKind.Sequential)]
public struct SpPoseInfo {
    public double time;
    public long framesSeen;
    public int valid, coldStart, timeRejected, modelFramesRun;
    [MarshalAs(UnmanagedType.ByValArray, SizeConst = 3)] public int[] inputStatus;
    [MarshalAs(UnmanagedType.ByValArray, SizeConst = 3)] public uint[] inputReasons;
}

[StructLayout(LayoutKind.Sequential)]
public struct SpCalibrationOptions {
    public int structSize, floorKnown;
    public double floorHeight, minSeconds;
}

[StructLayout(LayoutKind.Sequential)]
public struct SpCalibrationResult {
    public double floorHeight, userHeight;
    [MarshalAs(UnmanagedType.ByValArray, SizeConst = 4)] public double[] leftRotationXyzw;
    [MarshalAs(UnmanagedType.ByValArray, SizeConst = 4)] public double[] rightRotationXyzw;
    public double positionSpreadM;
}

public static class SparsePose {
    const string Lib = "sparsepose_c";  // libsparsepose_c.so / sparsepose_c.dll in Assets/Plugins
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern IntPtr sp_version();
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern IntPtr sp_last_error();
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern void sp_tracker_options_default(ref SpTrackerOptions o);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern IntPtr sp_tracker_create(
        [MarshalAs(UnmanagedType.LPStr)] string modelPath, ref SpTrackerOptions o);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern void sp_tracker_destroy(IntPtr t);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern int sp_tracker_reset(IntPtr t);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern int sp_tracker_push(
        IntPtr t, double time, ref SpDevicePose head, ref SpDevicePose left, ref SpDevicePose right);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern int sp_tracker_get_pose(
        IntPtr t, [Out] double[] localXyzw, [Out] double[] localMatrices, [Out] double[] globalPositions,
        [Out] double[] globalXyzw, [Out] double[] rootTranslation, out SpPoseInfo info);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern int sp_tracker_get_warnings(IntPtr t, out uint warnings);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern void sp_calibration_options_default(ref SpCalibrationOptions o);
    [DllImport(Lib, CallingConvention = CallingConvention.Cdecl)] public static extern int sp_tracker_calibrate(
        IntPtr t, int count, double[] times, SpDevicePose[] heads, SpDevicePose[] lefts, SpDevicePose[] rights,
        ref SpCalibrationOptions o, out SpCalibrationResult result);
    public static string LastError() => Marshal.PtrToStringAnsi(sp_last_error());
}
