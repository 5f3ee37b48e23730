// Installs the IWER WebXR emulator with a Meta Quest 3 profile (the browser tests inject this
// before the page loads); the tests drive the device through window.__xrDevice.
import { XRDevice, metaQuest3 } from 'iwer';

const device = new XRDevice(metaQuest3);
device.installRuntime({ forceInstall: true });
window.__xrDevice = device;
