// Asks lcm-spy's own type database (lcm.spy.LCMTypeDatabase, which scans the class
// path exactly as lcm-spy does) for the class of each fingerprint given as
// "fingerprint_hex:bytes_hex", decodes the bytes with that class as lcm-spy does, and
// prints one line per argument: "OK <class>" or "MISSING"/"UNDECODABLE <reason>".
import lcm.spy.LCMTypeDatabase;

public class SpyCheck {
    public static void main(String[] args) throws Exception {
        LCMTypeDatabase db = new LCMTypeDatabase();
        for (String arg : args) {
            String[] parts = arg.split(":");
            long fp = Long.parseUnsignedLong(parts[0], 16);
            Class<?> cls = db.getClassByFingerprint(fp);
            if (cls == null) {
                System.out.println("MISSING " + parts[0]);
                continue;
            }
            byte[] data = new byte[parts[1].length() / 2];
            for (int i = 0; i < data.length; i++) {
                data[i] = (byte) Integer.parseInt(parts[1].substring(2 * i, 2 * i + 2), 16);
            }
            try {
                Object o = cls.getConstructor(byte[].class).newInstance((Object) data);
                System.out.println("OK " + cls.getName());
            } catch (Exception e) {
                System.out.println("UNDECODABLE " + cls.getName() + " " + e.getCause());
            }
        }
    }
}
