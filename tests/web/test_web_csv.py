"""The viewer's CSV download of several jobs: one tidy table with a job column."""

import csv
import io

from web.viewer import joined_csv


def test_several_jobs_one_table_with_a_job_column():
    a = "phase,time,x,u\ncruise,0,1,2\nbunt,1,3,\n"
    b = "phase,time,x,lambda_x\nmain,0,5,0.5\n"
    text = joined_csv([("job-a", a), ("job-b", b)])
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["job", "phase", "time", "x", "u", "lambda_x"]
    assert rows[1:] == [["job-a", "cruise", "0", "1", "2", ""], ["job-a", "bunt", "1", "3", "", ""],
                        ["job-b", "main", "0", "5", "", "0.5"]]
    assert "#" not in text  # no block headers: pandas.read_csv reads it as it is
