# The PACS the daemons search and retrieve from (docs/PACS.md). Every key becomes SURLENS_<FLAG>
# in the daemon's environment (envFrom); remove what your site does not use. Credentials are not
# here: they come from the Secret surlens-pacs (key `credentials`, one line `basic USER:PASSWORD`
# or `bearer TOKEN`).
apiVersion: v1
kind: ConfigMap
metadata:
  name: surlens-pacs
data:
  SURLENS_PACS_DICOMWEB: "https://pacs.example.org/dicom-web"
  SURLENS_PACS_CREDENTIALS: "/run/secrets/surlens-pacs/credentials"
  SURLENS_AE_TITLE: "SURLENS"
