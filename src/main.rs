fn main() {
    unsafe {
        let d = embree4_sys::rtcNewDevice(std::ptr::null());
        println!("device {:?} err {:?}", d, embree4_sys::rtcGetDeviceError(d));
        embree4_sys::rtcReleaseDevice(d);
    }
}
